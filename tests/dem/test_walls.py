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
from tests.support import EPS, roundings

G = 9.81


def test_settled_column_floor_force_equals_weight():
    n = 8
    x = np.zeros((n, 3))
    x[:, 2] = R + np.arange(n) * 2 * R * 1.0005
    d = DEM(scene(x, meshes=[floor()]), DEMSettings())
    d.step(60000)
    M = d.m.sum()
    W = M * G
    n_steps = 2000
    P0, F0 = d.m @ d.v[:, 2], d.forces()[:, 2].sum()
    fz, sum_abs_f, sum_mv, vmax = [], 0.0, 0.0, 0.0
    for _ in range(n_steps):
        d.step(1)
        fz.append(-d.mesh_force("floor")[2])
        sum_abs_f = max(sum_abs_f, float(np.abs(d.forces()).sum()))
        sum_mv = max(sum_mv, float(d.m @ np.abs(d.v[:, 2])))
        vmax = max(vmax, float(np.abs(d.v).max()))
    T = n_steps * d.dt
    F1 = d.forces()[:, 2].sum()
    # the balance of test_settled_bed_in_a_box_floor_and_walls_carry_the_weight (its docstring):
    # the mean floor force over the window is the weight minus the column's momentum change,
    # |P_N - P_0| / T <= 2 M max|v| / T, and the end kicks' (F_N - F_0) / 2N, to the rounding of
    # the kicks and the force sums
    tol = 64 * EPS * (W + sum_abs_f + n_steps * sum_mv / T)
    assert abs(np.mean(fz) - W) <= 2 * M * vmax / T + abs(F1 - F0) / (2 * n_steps) + tol
    # settled: the drop's impact speed, sqrt(2 g 8 gaps of 0.5 um) = 9 mm/s, damped below 1 %
    # (then the bound above is below 0.4 % of W)
    assert vmax < 1e-4


def test_settled_bed_in_a_box_floor_and_walls_carry_the_weight():
    """The box carries the weight and nothing else: its mean force over a window is the weight
    minus the bed's momentum change, to rounding, and the lateral part is what the residual motion
    of the bed explains.

    Where the bounds come from. Pair forces cancel (Newton's third law), so the total force on the
    bed at step n is F_n = M g - f_n (f_n: the bed's force on the box, mesh_force). Velocity Verlet
    kicks dt/2 F_n twice, so P_N - P_0 = dt (F_0/2 + F_1 + ... + F_{N-1} + F_N/2) exactly, i.e.
    mean(f_1..f_N) = M g - (P_N - P_0)/T - (F_N - F_0)/(2N), T = N dt. The rounding of that
    balance: each step rounds the kicks (eps sum |F_i| per step, and eps m |v| per velocity) and
    the box's force sums (eps of its magnitude, ~W), so the balance holds to
    c eps (W + max sum |F_i| + N max sum m|v| / T) with c = 64 for the sums' lengths (contacts per
    mesh, spheres); measured on numpy 2.4.6/numba 0.68.1: 5e-18 W lateral, 7e-16 W vertical,
    below a bound of a few 1e-14 W. The lateral mean is then |dP|/T <= 2 max|P| / T <=
    2 sqrt(2 M Ek) / T (Cauchy-Schwarz) for the kinetic energy Ek left in the bed. The former bound 1e-3 W was a value measured once:
    the residual vibration left after 60000 steps differs with the rounding of a platform, and
    numpy 2.4.6/scipy 1.17.1/numba 0.68.1 on a fresh machine gave 2e-3 W.
    """
    from granucond_fmu.geometry.insertion import BoxRegion, Insertion, SizeDistribution, insert

    p = insert(Insertion(BoxRegion((0, 0, 0), (4e-3, 4e-3, 8e-3)), count=60, material="m",
                         distribution=SizeDistribution("uniform", 0.4e-3, 0.5e-3), seed=2))
    s = scene(p.x, r=p.radius, mu=0.3,
              meshes=[Mesh("box", box((0, 0, 0), (4e-3, 4e-3, 9e-3), open_top=True), "m")])
    d = DEM(s, DEMSettings())
    d.step(60000)
    M = d.m.sum()
    W = M * G
    Mg = np.array([0.0, 0.0, -W])
    n_steps = 1000
    P0, F0 = d.m @ d.v, d.forces().sum(axis=0)  # d.m and d.v in the engine's order, both
    f, sum_abs_f, sum_mv, ek = [], 0.0, 0.0, 0.0
    for _ in range(n_steps):
        d.step(1)
        f.append(d.mesh_force("box"))
        sum_abs_f = max(sum_abs_f, float(np.abs(d.forces()).sum()))
        sum_mv = max(sum_mv, float(d.m @ np.linalg.norm(d.v, axis=1)))
        ek = max(ek, d.kinetic_energy())
    T = n_steps * d.dt
    P1, F1 = d.m @ d.v, d.forces().sum(axis=0)
    f = np.mean(f, axis=0)
    # the settling criterion: the bed's vertical momentum change over the window is below 0.5 %
    # of the weight's impulse (measured 1.2e-4); the balance below accounts for the rest exactly
    assert -f[2] == pytest.approx(W, rel=0.005)
    balance = Mg - (P1 - P0) / T - (F1 - F0) / (2 * n_steps)
    eps = np.finfo(float).eps
    tol = 64 * eps * (W + sum_abs_f + n_steps * sum_mv / T)  # the docstring's rounding
    assert np.abs(f - balance).max() <= tol  # all of the box's load is weight and momentum change
    lateral = 2 * np.sqrt(2 * M * ek) / T + np.abs(F1 - F0)[:2].max() / (2 * n_steps)
    assert np.abs(f[:2]).max() <= lateral + tol  # what the bed's residual motion explains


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
    # the servo's law v = v_max gain (F_t - F) / F_t makes mean F / F_t - 1 the lid's mean speed
    # over the window against v_max (gain 1): its transient (time constant ~1 ms) has decayed for
    # 12000 steps (31 ms) to e^-31, and 1 % of v_max bounds the bed's creep under the lid (8e-5
    # seen); a servo pushing the wrong way stalls at F = 0
    assert np.mean(f) / area == pytest.approx(P, rel=0.01)
    assert d.mesh_displacement("lid")[2] < 0
    # the plate's centroid plus the servo's offset: a few roundings at 2 mm either way
    z_lid = 2 * s0 + 0.02e-3 + d.mesh_displacement("lid")[2]
    assert d.mesh_position("lid")[2] == pytest.approx(z_lid, rel=roundings(16))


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
    # the engine's clock is the test's t; the phase 2 pi f t (0.94 rad) and its sin and cos round
    # a few times either way, the velocity mesh's offset is a sum of 3000 steps (3000 eps/2 of it,
    # 3.3e-13): 1e-9 keeps 3000x, and a step too many or too few is off by 3e-4
    assert d.mesh_displacement("osc")[2] == pytest.approx(A * math.sin(2 * math.pi * f * t),
                                                          rel=1e-9)
    assert d.mesh_velocity("osc")[2] == pytest.approx(A * 2 * math.pi * f
                                                      * math.cos(2 * math.pi * f * t),
                                                      rel=1e-9)  # as above
    assert d.mesh_displacement("mov")[0] == pytest.approx(0.01 * t, rel=1e-9)  # as above


def test_moving_plate_pushes_a_sphere():
    # a plate moving up at 0.1 m/s lifts a sphere resting on it (gravity on): the sphere ends up
    # moving with the plate
    d = DEM(scene([[0.001, 0.0, R - 1e-7]], meshes=[floor()]), DEMSettings(),
            motions={"floor": MeshMotion("velocity", velocity=(0, 0, 0.1))})
    d.step(40000)
    # the sphere's bounces (e = 0.5) end within 2 (2 v / g) = 0.04 s; resting, its contact
    # oscillation (w = 1.3e4 /s) decays with Tsuji's damping ratio ~0.2 by e^-200 over the 0.06 s
    # left: the sphere moves with the plate to rounding (3e-13 seen), 1e-9 keeps 3000x
    assert d.velocities()[0, 2] == pytest.approx(0.1, rel=1e-9)
    # it rides R - delta above the plate, delta = 9.2e-8 m, the Hertz overlap of m g (1.8e-4 R);
    # left behind, it would be off by the plate's 10 mm
    assert d.positions()[0, 2] - d.mesh_displacement("floor")[2] == pytest.approx(R, rel=1e-3)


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
    # restitution to O(dt / t_c), as test_contact_model.py's head-on collisions (t_c = 92 us)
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
    assert d.dt == pytest.approx(0.05 * tR, rel=roundings(4))  # the same t_R times the fraction


def test_contacts_export_for_the_electrics():
    x = [[0, 0, R - 1e-6], [2 * R - 2e-6, 0, R - 1e-6]]
    sc_ = scene(x, meshes=[floor()])
    sc_.conductivity.meshes = ["floor"]
    d = DEM(sc_, DEMSettings(gravity=(0, 0, 0)))
    pairs, walls = d.contacts()
    assert pairs.i.tolist() == [0] and pairs.j.tolist() == [1]
    # the distance of centres on a line and to a plate at z = 0: |x_j - x_i| and the height, a
    # few roundings of the closest point (0 seen)
    assert pairs.d[0] == pytest.approx(2 * R - 2e-6, rel=roundings(4))
    assert walls.particle.tolist() == [0, 1] and walls.mesh.tolist() == [0, 0]
    np.testing.assert_allclose(walls.h, R - 1e-6, rtol=roundings(8))
    np.testing.assert_allclose(walls.point[:, 2], 0.0, atol=roundings(8, R))


def test_stl_mesh_wall(tmp_path):
    from granucond_fmu.dem import stl_mesh
    from granucond_fmu.geometry.stl import write_stl

    path = tmp_path / "floor.stl"
    write_stl(path, plate((0, 0, 0), 10.0, 10.0, n=3), binary=True)  # in mm
    wall = stl_mesh("floor", path, "m", scale=1e-3)
    d = DEM(scene([[1e-3, 0.5e-3, R + 1e-6]], e=0.5, meshes=[wall]),
            DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=np.array([[0, 0, -0.5]])))
    d.step(4000)
    assert d.velocities()[0, 2] / 0.5 == pytest.approx(0.5, rel=0.01)  # O(dt / t_c), as a plate
