"""Rotating meshes in the built-in DEM: the pose against Rodrigues (composed with translation and
timed changes), a sphere carried by a spinning disk, a half-filled drum in the rolling regime at
Froude 1e-3 with the drive torque against the bed's gravity moment, the body-frame contact search
against a rewritten mesh, the saved state, the scene keys."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from granucond_fmu.geometry.packings import drum_half_fill
from granucond_fmu.dem import DEM, DEMSettings, MeshMotion
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.contacts import wall_contacts
from granucond_fmu.geometry.primitives import box, cylinder, plate
from granucond_fmu.io import state_file
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                 Particles, Scene)

from tests.support import R, dem_scene as scene
from tests.support import roundings

G = 9.81


def turn(w, t):
    """The rotation by |w| t about w (3,) [rad/s], as the matrix exponential of its cross-product
    matrix (scipy), independent of the kernels' Rodrigues formula."""
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    return expm(K * t)


# --- (c) kinematics -------------------------------------------------------------------------------

def test_rotating_mesh_vertices_follow_rodrigues_composed_with_translation_and_changes():
    # a box mesh off the origin; one sphere far away (no contact), no gravity
    tri = box((0.01, -0.005, 0.002), (0.03, 0.01, 0.02))
    s = scene([[1.0, 1.0, 1.0]], meshes=[Mesh("m", tri, "m")])
    c1, v1 = np.array([0.02, -0.01, 0.004]), np.array([0.1, 0.0, -0.05])
    a1, om1 = np.array([1.0, 2.0, 3.0]), 3.0
    w1 = om1 * a1 / np.linalg.norm(a1)
    d = DEM(s, DEMSettings(gravity=(0, 0, 0), timestep=5e-6),
            motions={"m": MeshMotion("rotation", axis=tuple(a1), angular_velocity=om1,
                                     center=tuple(c1), velocity=tuple(v1))})
    v0 = d.meshes.meshes[0].vertices.copy()
    d.step(40000)  # 0.2 s: 0.6 rad
    t = d.time
    expect = c1 + v1 * t + (v0 - c1) @ turn(w1, t).T
    # Rodrigues from the start pose at each step (no summed increments) against scipy's expm
    # (accurate to a few eps for a skew matrix): ~16 roundings either way at the vertices' scale
    # (0.6 eps of it seen); a turn by one step more (1.5e-5 rad) moves them by 3e-7 m
    scale = np.abs(expect).max()
    b1 = roundings(32, scale)
    assert np.abs(d.trimeshes()[0].vertices - expect).max() <= b1
    # w = om a/|a| and c1 + v1 t: a norm (5 operations) and a scaling (2), or a product and a sum,
    # in each evaluation, so 2 x 7 roundings at their magnitudes
    assert np.abs(d.mesh_angular_velocity("m") - w1).max() <= roundings(14, w1)
    assert np.abs(d.mesh_center("m") - (c1 + v1 * t)).max() <= roundings(4, c1 + v1 * t)
    assert np.abs(d.mesh_velocity("m") - v1).max() == 0.0
    # a translation from the turned pose (the rotation kept), then a second rotation about another
    # axis and centre from where the mesh is: the poses compose
    d.set_motion("m", MeshMotion("velocity", velocity=(0.0, 0.2, 0.0)))
    d.step(10000)
    p1 = expect + np.array([0.0, 0.2, 0.0]) * (d.time - t)
    # the translation's offset is a sum of 10000 steps v dt: 10000 eps/2 of it in the worst case
    b2 = b1 + roundings(10000, 0.2 * (d.time - t))
    assert np.abs(d.trimeshes()[0].vertices - p1).max() <= b2
    assert np.abs(d.mesh_angular_velocity("m")).max() == 0.0
    t1 = d.time
    c2, w2 = np.array([0.0, 0.05, 0.0]), np.array([0.0, 0.0, -5.0])
    d.set_motion("m", MeshMotion("rotation", axis=(0, 0, 2), angular_velocity=-5.0,
                                 center=tuple(c2)))
    d.step(20000)
    p2 = c2 + (p1 - c2) @ turn(w2, d.time - t1).T
    b3 = b2 + b1  # the second turn from the pose it found, its own Rodrigues against expm
    assert np.abs(d.trimeshes()[0].vertices - p2).max() <= b3
    # the accessors: the centroid and the rotation since the start describe the same pose
    Rm = d.mesh_rotation("m")
    c0 = v0.mean(axis=0)
    # the composed rotation applied once more, and the centroid's mean of the vertices
    assert np.abs((v0 - c0) @ Rm.T + c0 + d.mesh_displacement("m") - p2).max() <= b3 + b1
    assert np.abs(Rm @ Rm.T - np.eye(3)).max() <= roundings(32)  # products of Rodrigues turns
    assert np.allclose(d.mesh_position("m"), p2.mean(axis=0), rtol=0, atol=b3 + b1)
    # stopped: it keeps its pose and drags nothing
    d.set_motion("m", MeshMotion("fixed"))
    d.step(100)
    assert np.abs(d.trimeshes()[0].vertices - p2).max() <= b3  # the pose it stopped in
    assert not d.mesh_angular_velocity("m").any() and not d.mesh_velocity("m").any()


def test_rotation_settings_are_checked():
    s = scene([[1.0, 1.0, 1.0]], meshes=[Mesh("m", plate((0, 0, 0), 0.01, 0.01), "m")])
    with pytest.raises(SceneError, match="center") as e:
        DEM(s, motions={"m": MeshMotion("rotation", angular_velocity=1.0)})
    assert e.value.key == "mesh[m].motion.center"
    with pytest.raises(SceneError, match="axis") as e:
        DEM(s, motions={"m": MeshMotion("rotation", axis=(0, 0, 0), angular_velocity=1.0,
                                        center=(0, 0, 0))})
    assert e.value.key == "mesh[m].motion.axis"


# --- (a) a sphere on a spinning disk --------------------------------------------------------------

SEG = 24
DISK = cylinder((0, 0), 0.02, 0.0, 0.01, segments=SEG, caps=True)[-2 * SEG:-SEG]  # floor fan


def spinning_disk(omega=2.0, r0=6e-3, mur=0.1):
    s = scene([[r0, 0.0, 0.999 * R]], mu=0.5, mur=mur, meshes=[Mesh("disk", DISK, "m")])
    return DEM(s, DEMSettings(), motions={"disk": MeshMotion(
        "rotation", axis=(0, 0, 1), angular_velocity=omega, center=(0, 0, 0))})


def test_sphere_at_rest_on_a_spinning_disk_is_carried_at_the_disk_speed():
    # a sphere put down at rest at r0 = 6 mm on a disk spinning at 2 rad/s about z (mu = 0.5,
    # rolling friction 0.1). After the start's slip it rides with the disk: at rest in the
    # disk's frame, so it circles at w r0 at a constant lag angle. Co-rotation needs the
    # centripetal w^2 r0 = 0.024 m/s^2 from friction (mu g = 4.9) and, as friction's moment about
    # the centre must then be held by the rolling torque, w^2 r0 <= mu_r g = 0.98 m/s^2 (without
    # rolling resistance a ball on a turntable is not carried: it orbits at 2 w / 7).
    omega, r0 = 2.0, 6e-3
    d = spinning_disk(omega, r0)
    n = int(0.002 / d.dt)
    ts, speed, az = [], [], []
    for _ in range(300):  # 0.6 s, 69 degrees of the disk
        d.step(n)
        p, v = d.positions()[0], d.velocities()[0]
        ts.append(d.time)
        speed.append(math.hypot(v[0], v[1]))
        az.append(math.atan2(p[1], p[0]))
    ts, speed, az = np.array(ts), np.array(speed), np.unwrap(az)
    lag = omega * ts - az
    late = ts > 0.2
    # The speed is w r, at rest in the disk's frame, but for the rolling spring's rocking (period
    # 2 pi sqrt(7/5 m R^2 / k_r) = 3.4 ms, +-2 % at t = 0.2 s and decaying): sampled every 2 ms,
    # a sinusoid of amplitude A sums over N samples to at most A / sin(pi 2 / 3.4) = 1.04 A, so the
    # mean of N = 200 is within 2 % / 200 = 1e-4 (9e-5 seen); 1e-3 keeps 10x. The rocking moves
    # the sphere by A w r0 P / 2 pi = 2e-7 m, a lag swing of 4e-5 rad (7e-5 rad peak to peak
    # seen): 1e-3 rad keeps 15x; a sphere the disk did not carry would lag 0.8 rad. The start's
    # slip (the lag 0.56 deg) moves it sideways by the lag's arc, radially by r0 lag^2 / 2 = 5e-5
    # of r0 (2e-5 seen): 1e-3 keeps 20x.
    assert speed[late].mean() == pytest.approx(omega * r0, rel=1e-3)
    assert np.ptp(lag[late]) < 1e-3
    assert 0.0 < lag[late].mean() < math.radians(2.0)  # the start's slip: a lag, not a lead
    assert math.hypot(*d.positions()[0, :2]) == pytest.approx(r0, rel=1e-3)
    assert d.contact_counts()[1] == 1
    # the body-frame contact search (centres turned back) agrees with a search on the turned
    # vertices
    _, w = d.contacts(mesh_order="scene")
    # the radii in scene order: the sphere of scene index tag[k] sits in internal slot k
    ref = wall_contacts(d.positions(), d.r[np.argsort(d.tag)], d.trimeshes())
    assert len(w.h) == len(ref.h) == 1
    # the same closest-point formula on centres turned back vs on turned vertices: the turn's
    # rotation (3x3 product, 5 roundings per entry) and back, ~16 roundings at the positions'
    # magnitude (1e-15 m before: the same order, 4.5 ulps of 1e-3 m)
    scale = np.abs(d.positions()).max()
    assert np.abs(w.point - ref.point).max() <= roundings(16, scale)
    assert abs(w.h[0] - ref.h[0]) <= roundings(16, scale)
    # the drive: the bed's torque on the disk about its axis is minus the rate of change of the
    # sphere's angular momentum about it, 0 in steady co-rotation (the centripetal friction points
    # at the axis), against the m g r0 of its weight's moment about a horizontal axis
    tq = d.mesh_torque("disk")
    m = d.m[0]
    # the z torque is r0 times the rocking's tangential force, m A w r0 2 pi / P with A = 1.8e-3
    # at the end: 3.3e-3 of m g r0 at its peaks (sampled each step over 10 ms); 1e-2 keeps 3x
    assert abs(tq[2]) < 1e-2 * m * G * r0
    # about a horizontal axis: the weight's moment m g r, r within 1e-3 of r0 (above), plus the
    # rolling torque, at most its limit mu_r R m g = 8.3e-3 of m g r0: within 1 % in all
    assert math.hypot(tq[0], tq[1]) == pytest.approx(m * G * r0, rel=0.01)


def test_ball_on_a_turntable_rolls_on_a_circle_at_two_sevenths_of_its_spin():
    # without rolling resistance the sphere is not carried: put at rest on the spinning disk it
    # sticks at once (the disk slides under it by u = w r0 at first: no-slip rolling takes 2/7 of
    # that, v = 2 u / 7), then rolls without slipping with m dv/dt = F, I dw/dt = r x F and the
    # contact at the disk's velocity, which gives dv/dt = (2/7) w_disk x v: a circle at constant
    # speed 2 w r0 / 7 whose velocity turns at 2 w / 7 (the ball on a turntable: Weltner 1979,
    # Am. J. Phys. 47, 984). That is rigid-body rolling: the contact's lever R - delta and the
    # Mindlin spring's compliance change it by O(delta / R) = 1.8e-4 (speed 2.6e-4, turning rate
    # 6.6e-5 seen): 2e-3 and 1e-3 keep 8x and 5x that; a ball carried at w r0 is 3.5x as fast.
    # The stick's tangential transient (w_t ~ 1e4 /s, Tsuji damping ratio ~0.2) has decayed by
    # e^-100 after 0.05 s: the speed is constant to 1e-4 (5e-8 seen).
    omega, r0 = 2.0, 6e-3
    d = spinning_disk(omega, r0, mur=None)
    n = int(0.005 / d.dt)
    ts, vs = [], []
    for _ in range(100):  # 0.5 s
        d.step(n)
        ts.append(d.time)
        vs.append(d.velocities()[0, :2].copy())
    ts, vs = np.array(ts), np.array(vs)
    late = ts > 0.05
    speed = np.linalg.norm(vs[late], axis=1)
    heading = np.unwrap(np.arctan2(vs[late, 1], vs[late, 0]))
    assert speed.mean() == pytest.approx(2.0 / 7.0 * omega * r0, rel=2e-3)  # O(delta / R), above
    assert speed.std() < 1e-4 * speed.mean()  # the stick's transient decayed, above
    assert np.polyfit(ts[late], heading, 1)[0] == pytest.approx(2.0 / 7.0 * omega,
                                                                rel=1e-3)  # O(delta / R)


def test_spinning_bar_keeps_its_candidate_list_complete():
    # a bar 40 mm long spinning at 20 rad/s about its own centre (its centroid stays put: only the
    # rotation's |dR| r_max triggers the list rebuilds while the sphere rests) comes round to a
    # sphere resting on a floor 90 degrees ahead and sweeps it on; at every check the contacts
    # the step kernel sees on its candidate list are all the contacts a fresh search finds on the
    # turned vertices
    bar = box((-0.02, -1e-3, 0.2e-3), (0.02, 1e-3, 2.2e-3))
    s = scene([[0.0, 0.015, 0.999 * R]], mu=0.3,
              meshes=[Mesh("floor", plate((0, 0, 0), 0.05, 0.05, n=4), "m"), Mesh("bar", bar, "m")])
    d = DEM(s, DEMSettings(), motions={"bar": MeshMotion(
        "rotation", axis=(0, 0, 1), angular_velocity=20.0, center=(0, 0, 0))})
    builds = d.n_builds
    seen = 0
    for _ in range(600):  # 0.093 s: 106 degrees
        d.step(60)
        _, w = d.contacts(mesh_order=["bar"])
        k = d.meshes.mesh_of[d.ct] == 1
        assert int(np.count_nonzero(d.now[k])) == len(w.h)
        seen += len(w.h)
    assert seen > 0
    # swept on at about the bar's speed there, 20 rad/s x 15 mm = 0.3 m/s
    assert np.linalg.norm(d.velocities()[0]) > 0.1
    assert d.n_builds - builds > 20  # rebuilt as it turned (0.1 mm skin, 24 mm of sweep to it)
    # a turn about z keeps z as it was (R_zz = 1, R_zx = R_zy = 0 exactly), the centre's z taken
    # off and put back: a few roundings of 2.2 mm
    assert np.ptp(d.trimeshes()[1].vertices[:, 2]) == pytest.approx(2e-3, abs=roundings(8, 2.2e-3))


# --- (b) the rotating drum ------------------------------------------------------------------------

def half_fill(Rd, L, rp, seed=1, packing=0.56):
    return drum_half_fill(Rd, L, rp, seed, packing)


def drum(rp=4e-3, size=20, length=3, n_seg=48, mur=0.05, E=1e6, seed=1):
    """A DEM of a drum of radius size * rp [m] (axis z, length `length` diameters, with caps; mu
    0.5, restitution 0.5, rolling friction mur), gravity along -y, half filled with glass spheres
    of radius 0.9-1 rp on a jittered hexagonal lattice, turning at Froude w^2 R / g = 1e-3 from
    t = 0 (the bed settles in the first degrees). Returns (dem, w [rad/s], drum radius [m])."""
    Rd, L = size * rp, length * 2 * rp
    x, r = half_fill(Rd, L, rp, seed)
    glass = Material("glass", density=2500.0, youngsModulus=E, poissonsRatio=0.3,
                     thermalConductivity=1.0, thermalCapacity=800.0)
    it = MaterialInteraction(("glass", "glass"), coefficientRestitution=0.5,
                             coefficientFriction=0.5, coefficientRollingFriction=mur)
    sc = Scene([glass], [it], [Mesh("drum", cylinder((0, 0), Rd, 0.0, L, n_seg, caps=True),
                                    "glass")],
               Particles(x, r, np.full(len(x), "glass", dtype=object)),
               ConductivitySettings(meshes=[]))
    w = math.sqrt(1e-3 * G / Rd)
    d = DEM(sc, DEMSettings(gravity=(0, -G, 0)), motions={"drum": MeshMotion(
        "rotation", axis=(0, 0, 1), angular_velocity=-w, center=(0, 0, 0))})
    return d, w, Rd


def drum_record(d, w, Rd, turn_to_deg, every_deg=4.0):
    """Step the drum to turn_to_deg degrees, recording every every_deg degrees: the surface angle
    from the bed's centre of mass (deg), the drive torque (z, N m), the bed's gravity moment about
    the axis (N m), the 95 % quantile of the speeds relative to the drum's rigid turn / (w Rd),
    and the rms distance of the surface spheres from their fitted line (m)."""
    m = d.m[np.argsort(d.tag)]
    n = int(math.radians(every_deg) / w / d.dt)
    rows = []
    while math.degrees(w * d.time) < turn_to_deg:
        d.step(n)
        p, v = d.positions(), d.velocities()
        xc = m @ p / m.sum()
        # a flat surface cuts the drum's circle in a segment whose centroid lies on the normal to
        # the surface through the axis (at any fill): its angle from the vertical is the
        # surface's inclination
        ang = math.degrees(math.atan2(-xc[0], -xc[1]))
        moment = -G * m.sum() * xc[0]
        vrig = np.stack([w * p[:, 1], -w * p[:, 0], np.zeros(len(p))], axis=1)  # (-w z) x p
        q95 = np.quantile(np.linalg.norm(v - vrig, axis=1), 0.95) / (w * Rd)
        top = []
        edges = np.linspace(-0.6 * Rd, 0.6 * Rd, 9)
        for lo, hi in zip(edges[:-1], edges[1:]):
            k = np.flatnonzero((p[:, 0] >= lo) & (p[:, 0] < hi))
            if len(k):
                top.append(p[k[np.argmax(p[k, 1])], :2])
        top = np.array(top)
        fit = np.polyfit(top[:, 0], top[:, 1], 1)
        rms = float(np.sqrt(np.mean((top[:, 1] - np.polyval(fit, top[:, 0])) ** 2)))
        rows.append((math.degrees(w * d.time), ang, d.mesh_torque("drum")[2], moment, q95, rms))
    return np.array(rows)


def check_rolling(rows, rp, from_deg, lo_deg, hi_deg, max_std):
    """The rolling regime's marks over the rows past from_deg: a steady, flat free surface at a
    dynamic angle in [lo_deg, hi_deg] with a flowing layer at every sample; the drive torque
    balancing the bed's gravity moment (on average: the bed's angular momentum is steady)."""
    k = rows[:, 0] >= from_deg
    turned, ang, torque, moment, q95, rms = rows[k].T
    assert len(ang) >= 8
    assert lo_deg < ang.mean() < hi_deg, ang
    assert ang.std() < max_std, ang
    # a flowing surface layer at every sample (slumping would show instants of none): the
    # fastest 5 % move at over 0.3 w R against the drum, where the bed moving with the drum
    # (the first degrees) measures 0.01-0.03
    assert q95.min() > 0.3, q95
    assert rms.mean() < 0.5 * 2 * rp, rms  # flat: the surface spheres within half a diameter
    assert torque.mean() == pytest.approx(moment.mean(), rel=0.03)
    return ang


def test_half_filled_drum_at_froude_1e3_rolls_at_its_dynamic_angle():
    # 335 glass spheres (d = 7.2-8 mm) half fill a drum of 128 mm diameter, 3 diameters long, with
    # caps; mu 0.5, rolling friction 0.05. At Fr = 1e-3 a drum is in the rolling regime
    # (Mellmann 2001, Powder Technol. 118, 251: rolling for Fr ~ 1e-4 .. 1e-2): a flat surface at
    # a steady dynamic angle. The angle range: DEM of frictional spheres (mu 0.4-0.8) in long
    # drums gives 25-40 degrees (Yang, Zou & Yu 2003, Powder Technol. 130, 138); frictional end
    # walls close together raise it (Dury et al. 1998, PRE 57, 4491; Zhou et al. 2001, PRE 64,
    # 021301), so 25-45 degrees here. Measured (seeds 1, 2) from 48 to 88 degrees: 36.0 +- 2.9 and
    # 35.3 +- 2.1 deg, the fastest 5 % at >= 0.63 w R, torque / moment 0.997 and 1.012, surface
    # rms 0.33 d; 12-25 s on 2 shared cores.
    d, w, Rd = drum(size=16)
    assert 300 < d.n < 380
    rows = drum_record(d, w, Rd, 84.0)
    ang = check_rolling(rows, 4e-3, 48.0, 25.0, 45.0, 4.0)
    print(f"drum: {d.n} spheres, dynamic angle {ang.mean():.1f} +- {ang.std():.1f} deg")


@pytest.mark.slow
def test_larger_drum_at_froude_1e3_rolls_at_its_dynamic_angle():
    # 544 spheres, a drum of 20 sphere radii, over 120 degrees. Measured (seeds 1, 2) from 48 to
    # 88 degrees: 35.6 +- 1.3 and 35.1 +- 1.2 deg, the fastest 5 % at >= 1.3 w R, torque / moment
    # 0.990 and 1.011; seed 1 from 48 to 124 degrees: 35.8 +- 2.0 deg (65 s on 2 shared cores)
    d, w, Rd = drum(size=20)
    assert 500 < d.n < 600
    rows = drum_record(d, w, Rd, 120.0)
    ang = check_rolling(rows, 4e-3, 48.0, 25.0, 45.0, 3.0)
    print(f"drum: {d.n} spheres, dynamic angle {ang.mean():.1f} +- {ang.std():.1f} deg")


# --- saved state ----------------------------------------------------------------------------------

def test_restart_of_a_rotating_mesh_steps_on_bit_for_bit():
    a = spinning_disk()
    a.step(30000)
    b = spinning_disk()
    b.step(15000)
    plain, arrays = b.export_state()
    blob = state_file.dumps({"dem": plain}, {f"dem/{k}": v for k, v in arrays.items()})
    header, arr = state_file.loads(blob, "restart")
    c = spinning_disk()
    c.import_state(header["dem"], state_file.Reader(arr, "restart", "dem/"))
    c.step(15000)
    assert c.time == a.time
    assert np.array_equal(c.positions(), a.positions())
    assert np.array_equal(c.angular_velocities(), a.angular_velocities())
    assert np.array_equal(c.mesh_rotation("disk"), a.mesh_rotation("disk"))
    assert np.array_equal(c.mesh_torque("disk"), a.mesh_torque("disk"))
    # a rotation entry that is not a rotation is refused
    bad = dict(arr)
    bad["dem/mesh_rot"] = 2.0 * bad["dem/mesh_rot"]
    with pytest.raises(state_file.StateError, match="mesh_rot"):
        spinning_disk().import_state(header["dem"], state_file.Reader(bad, "restart", "dem/"))


# --- the scene keys -------------------------------------------------------------------------------

def test_scene_rotation_keys_reach_the_dem(tmp_path):
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation.dynamics import mesh_motion

    (tmp_path / "p.csv").write_text("x,y,z,radius\n0.006,0,0.0004995,0.0005\n")
    (tmp_path / "s.toml").write_text("""
[simulation]
duration = 0.01
[[material]]
name = "m"
density = 8900.0
youngsModulus = 1e8
poissonsRatio = 0.3
specificElectricalResistance = 1.7e-8
[[material_interaction]]
materials = ["m", "m"]
coefficientFriction = 0.5
coefficientRestitution = 0.5
[enable_electrical_conductivity]
meshes = []
solve_system = false
[particles]
file = "p.csv"
material = "m"
[[mesh]]
id = "disk"
type = "plate"
center = [0.0, 0.0, 0.0]
size = [0.02, 0.02]
material = "m"
motion = {kind = "rotation", axis = [0, 0, 2], center = [0.001, 0.0, 0.0], angular_velocity = 3.0, velocity = [0.0, 0.0, 0.01], start = 0.002}
""")
    sc = load_scene(tmp_path / "s.toml")
    mo = sc.meshes[0].motion
    assert mo["kind"] == "rotation" and mo["start"] == 0.002
    m = mesh_motion(mo)
    assert (m.axis, m.center, m.angular_velocity, m.velocity) == (
        (0.0, 0.0, 2.0), (0.001, 0.0, 0.0), 3.0, (0.0, 0.0, 0.01))
    code, p = m.params(None)
    assert np.array_equal(p[3:6], [0.0, 0.0, 3.0]) and np.array_equal(p[7:10], [0.001, 0, 0])
    # through the Simulation: the rotation starts at its start time (a pending motion), turning
    # about its centre while that centre moves
    from granucond_fmu.simulation import Simulation

    sim = Simulation(sc)
    sim.initialize()
    sim.advance(0.004)
    dem = sim.dem
    ts = dem.meshes.par[0, 6]
    assert abs(ts - 0.002) <= dem.dt
    Rm = dem.mesh_rotation("disk")
    # Rodrigues at |w| tau and atan2 of its entries, a few roundings of entries ~1
    turned = math.atan2(Rm[1, 0], Rm[0, 0])
    assert turned == pytest.approx(3.0 * (dem.time - ts), abs=roundings(16))
    c = np.array([0.001, 0.0, 0.0]) + np.array([0.0, 0.0, 0.01]) * (dem.time - ts)
    assert np.abs(dem.mesh_center("disk") - c).max() <= roundings(4, c)  # c0 + v t: 2 + 2
    v0 = dem.meshes.meshes[0].vertices
    expect = c + (v0 - [0.001, 0.0, 0.0]) @ turn(np.array([0.0, 0.0, 3.0]), dem.time - ts).T
    # the first test's Rodrigues-against-expm bound, plus the centre's
    bound = roundings(32, np.abs(expect).max()) + roundings(4, c)
    assert np.abs(dem.trimeshes()[0].vertices - expect).max() <= bound
    text = (tmp_path / "s.toml").read_text().replace('kind = "rotation"', 'kind = "rotaton"')
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(SceneError, match="rotation"):
        load_scene(tmp_path / "s.toml")
