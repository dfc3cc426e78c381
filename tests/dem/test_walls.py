"""DEM with meshes, lists and steps: the settled column's floor force, the servo's pressure, the
oscillating mesh, the periodic Verlet list against brute force, history across rebuilds, the step."""

import math
import warnings

import numpy as np
import pytest

from granucond_fmu.dem import DEM, DEMSettings, MeshMotion
from granucond_fmu.dem.neighbor_list import build_pairs
from granucond_fmu.dem.timestep import rayleigh_time
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.primitives import box, plate
from granucond_fmu.scene import Mesh

from tests.support import NU, RHO, E, R, floor, dem_scene as scene

G = 9.81


def test_settled_column_floor_force_equals_weight():
    n = 8
    x = np.zeros((n, 3))
    x[:, 2] = R + np.arange(n) * 2 * R * 1.0005
    d = DEM(scene(x, meshes=[floor()]), DEMSettings())
    d.step(60000)
    W = d.m.sum() * G
    fz = []
    for _ in range(200):
        d.step(10)
        fz.append(-d.mesh_force("floor")[2])
    assert np.mean(fz) == pytest.approx(W, rel=0.005)
    assert np.abs(d.velocities()).max() < 1e-4


def test_settled_bed_in_a_box_floor_and_walls_carry_the_weight():
    # a small random bed in a frictionless-walled box: the floor carries all the weight
    from granucond_fmu.geometry.insertion import BoxRegion, Insertion, SizeDistribution, insert

    p = insert(Insertion(BoxRegion((0, 0, 0), (4e-3, 4e-3, 8e-3)), count=60, material="m",
                         distribution=SizeDistribution("uniform", 0.4e-3, 0.5e-3), seed=2))
    s = scene(p.x, r=p.radius, mu=0.3,
              meshes=[Mesh("box", box((0, 0, 0), (4e-3, 4e-3, 9e-3), open_top=True), "m")])
    d = DEM(s, DEMSettings())
    d.step(60000)
    W = d.m.sum() * G
    f = []
    for _ in range(100):
        d.step(10)
        f.append(d.mesh_force("box"))
    f = np.mean(f, axis=0)
    assert -f[2] == pytest.approx(W, rel=0.005)  # all vertical load goes to the mesh (floor+walls)
    assert abs(f[0]) < 1e-3 * W and abs(f[1]) < 1e-3 * W


def test_servo_reaches_its_pressure():
    nx = 3
    s0 = 2 * R * 1.01
    g = np.stack(np.meshgrid(*(np.arange(k) for k in (nx, nx, 2)), indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * s0
    L = nx * s0
    walls = Mesh("box", box((0, 0, 0), (L, L, 4 * s0), open_top=True), "m")
    lid = Mesh("lid", plate((L / 2, L / 2, 2 * s0 + 0.02e-3), L, L, flip=True), "m")
    sc = scene(x, mu=0.3, meshes=[walls, lid])
    P = 2000.0  # Pa over L^2 = 9.2e-6 m^2 -> 0.018 N, 40x the weight
    # the servo's time constant F / (v_max K_bed) ~ 1 ms must be long against a collision (0.06 ms)
    mo = MeshMotion("servo", direction=(0, 0, -1), target_pressure=P, max_velocity=0.002)
    d = DEM(sc, DEMSettings(gravity=(0, 0, -G)), motions={"lid": mo})
    d.step(12000)
    f = []
    for _ in range(200):
        d.step(10)
        f.append(d.mesh_force("lid")[2])
    area = L * L
    assert np.mean(f) / area == pytest.approx(P, rel=0.01)
    assert d.mesh_displacement("lid")[2] < 0
    assert d.mesh_position("lid")[2] == pytest.approx(2 * s0 + 0.02e-3 + d.mesh_displacement("lid")[2])


def test_oscillating_and_moving_meshes_follow_their_motion():
    A, f, v = 1e-4, 50.0, (0.01, 0.0, 0.0)
    meshes = [Mesh("osc", plate((0, 0, 0.05), 0.01, 0.01), "m"),
              Mesh("mov", plate((0, 0, -0.05), 0.01, 0.01), "m")]
    d = DEM(scene([[0, 0, 0]], meshes=meshes), DEMSettings(timestep=1e-6, gravity=(0, 0, 0)),
            motions={"osc": MeshMotion("oscillation", direction=(0, 0, 2), amplitude=A,
                                       frequency=f),
                     "mov": MeshMotion("velocity", velocity=v)})
    d.step(3000)
    t = d.time
    assert d.mesh_displacement("osc")[2] == pytest.approx(A * math.sin(2 * math.pi * f * t),
                                                          rel=1e-9)
    assert d.mesh_velocity("osc")[2] == pytest.approx(A * 2 * math.pi * f
                                                      * math.cos(2 * math.pi * f * t), rel=1e-9)
    assert d.mesh_displacement("mov")[0] == pytest.approx(0.01 * t, rel=1e-9)


def test_moving_plate_pushes_a_sphere():
    # a plate moving up at 0.1 m/s lifts a sphere resting on it (gravity on): the sphere ends up
    # moving with the plate
    d = DEM(scene([[0.001, 0.0, R - 1e-7]], meshes=[floor()]), DEMSettings(),
            motions={"floor": MeshMotion("velocity", velocity=(0, 0, 0.1))})
    d.step(40000)
    assert d.velocities()[0, 2] == pytest.approx(0.1, rel=0.01)
    assert d.positions()[0, 2] - d.mesh_displacement("floor")[2] == pytest.approx(R, rel=0.01)


def test_unknown_motion_kind_names_the_key():
    with pytest.raises(SceneError) as ei:
        DEM(scene([[0, 0, 0.01]], meshes=[floor()]), motions={"floor": MeshMotion("servos")})
    assert "kind" in ei.value.key and "servo" in str(ei.value)
    with pytest.raises(SceneError):
        DEM(scene([[0, 0, 0.01]], meshes=[floor()]), motions={"flor": MeshMotion("fixed")})


def brute_periodic_pairs(x, r, skin, lo, hi, per):
    L = np.asarray(hi) - np.asarray(lo)
    out = set()
    n = len(x)
    for i in range(n):
        for j in range(i + 1, n):
            dx = x[j] - x[i]
            dx = np.where(per, dx - L * np.round(dx / L), dx)
            if np.linalg.norm(dx) < r[i] + r[j] + skin:
                out.add((i, j))
    return out


def test_periodic_verlet_list_matches_brute_force():
    rng = np.random.default_rng(5)
    lo, hi = np.zeros(3), np.array([6e-3, 5e-3, 8e-3])
    x = rng.uniform(lo, hi, (300, 3))
    r = rng.uniform(0.3e-3, 0.5e-3, 300)
    per = np.array([True, True, False])
    i, j, img, shifts = build_pairs(x, r, 1e-4, lo, hi, per)
    got = {(min(a, b), max(a, b)) for a, b in zip(i.tolist(), j.tolist())}
    assert len(got) == len(i)  # each pair once
    assert got == brute_periodic_pairs(x, r, 1e-4, lo, hi, per)
    d = np.linalg.norm(x[j] + shifts[img] - x[i], axis=1)
    assert (d < r[i] + r[j] + 1e-4).all()


def test_periodic_bed_wraps_and_keeps_contacts():
    # a sphere crossing the periodic face hits its neighbour through the image
    x = [[0.2e-3, 1e-3, 1e-3], [5.9e-3 + 0.2e-3 - 2 * R - 1e-6, 1e-3, 1e-3]]  # image 1 um away
    v = np.array([[-0.2, 0, 0], [0.0, 0, 0]])
    d = DEM(scene(x, e=0.5), DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=v, skin=5e-5,
                                         periodic=(True, True, True), box_lo=(0, 0, 0),
                                         box_hi=(5.9e-3, 5e-3, 5e-3)))
    d.step(6000)
    u = d.velocities()
    assert u[1, 0] - u[0, 0] == pytest.approx(-0.5 * 0.2, rel=0.01)
    assert (d.positions()[:, 0] >= 0).all() and d.n_builds > 1
    assert d.kinetic_energy() < 0.5 * d.m[0] * 0.2 ** 2


def test_history_survives_rebuild_and_sort():
    # a sphere held on an incline below the friction threshold by rolling resistance keeps its
    # tangential spring across forced list rebuilds (with a spatial re-sort)
    from tests.support import dem_scene as sc

    th = 0.15
    grav = (G * math.sin(th), 0, -G * math.cos(th))
    x = np.array([[0.0, 0.0, R - 1e-7], [0.004, 0.0, R - 1e-7], [-0.004, 0.001, R - 1e-7]])
    d = DEM(sc(x, mu=0.5, mur=0.5, meshes=[floor()]), DEMSettings(gravity=grav))
    d.step(20000)
    h0 = {int(d.tag[p]): d.wh[k].copy() for k, p in enumerate(d.cp) if d.was[k]}
    # permute the internal order (as a spatial sort does), lists renumbered; then rebuild
    perm = np.array([2, 0, 1])
    inv = np.argsort(perm)
    for a in ("x", "xref", "v", "w", "f", "tq", "r", "m", "minv", "I", "iinv", "mat", "tag"):
        setattr(d, a, np.ascontiguousarray(getattr(d, a)[perm]))
    d.cp = np.ascontiguousarray(inv[d.cp], np.int32)
    d.rebuild_lists()
    h1 = {int(d.tag[p]): d.wh[k].copy() for k, p in enumerate(d.cp) if d.was[k]}
    assert h0.keys() == h1.keys() and len(h0) == 3
    for k in h0:
        np.testing.assert_array_equal(h0[k], h1[k])
    v0 = d.velocities()
    d.step(2000)
    assert np.abs(d.velocities()).max() < 1e-4 and np.abs(v0).max() < 1e-4  # still held


def test_user_step_above_limit_warns_with_the_limit():
    tR = float(rayleigh_time(R, RHO, E, NU))
    with pytest.warns(UserWarning, match="stable limit"):
        DEM(scene([[0, 0, 0]]), DEMSettings(timestep=tR))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = DEM(scene([[0, 0, 0]]), DEMSettings(timestep_fraction=0.05))
    assert d.dt == pytest.approx(0.05 * tR, rel=1e-12)


def test_contacts_export_for_the_electrics():
    x = [[0, 0, R - 1e-6], [2 * R - 2e-6, 0, R - 1e-6]]
    sc_ = scene(x, meshes=[floor()])
    sc_.conductivity.meshes = ["floor"]
    d = DEM(sc_, DEMSettings(gravity=(0, 0, 0)))
    pairs, walls = d.contacts()
    assert pairs.i.tolist() == [0] and pairs.j.tolist() == [1]
    assert pairs.d[0] == pytest.approx(2 * R - 2e-6, rel=1e-12)
    assert walls.particle.tolist() == [0, 1] and walls.mesh.tolist() == [0, 0]
    np.testing.assert_allclose(walls.h, R - 1e-6, rtol=1e-12)
    np.testing.assert_allclose(walls.point[:, 2], 0.0, atol=1e-15)


def test_stl_mesh_wall(tmp_path):
    from granucond_fmu.dem import stl_mesh
    from granucond_fmu.geometry.stl import write_stl

    path = tmp_path / "floor.stl"
    write_stl(path, plate((0, 0, 0), 10.0, 10.0, n=3), binary=True)  # in mm
    wall = stl_mesh("floor", path, "m", scale=1e-3)
    d = DEM(scene([[1e-3, 0.5e-3, R + 1e-6]], e=0.5, meshes=[wall]),
            DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=np.array([[0, 0, -0.5]])))
    d.step(4000)
    assert d.velocities()[0, 2] / 0.5 == pytest.approx(0.5, rel=0.01)
