"""A half-filled rotating drum at Froude number 1e-3 (scene.toml): the free surface's dynamic angle
of repose and the drive torque, through granucond_fmu.simulation.Simulation.

The spheres' start positions (particles.csv, written by `write_particles` when the file is missing)
half fill the drum: the lowest points of a jittered hexagonal lattice, radii 0.9-1 x 2 mm, seed 1.
Every 4 degrees of the drum the script records the surface angle two ways: from the bed's centre of
mass (a flat surface cuts the circle in a segment whose centroid lies on the surface's normal
through the axis, at any fill: its angle from the vertical is the surface's inclination) and from
a line fitted to the highest sphere of each of 8 bins across the middle 60 % of the diameter; and
the drum's drive torque (minus the bed's torque on the drum, dem.mesh_torque) against the bed's
gravity moment about the axis, M g x_cm, which it balances on average in steady flow.

    python examples/rotating_drum/run_example.py [outdir]

writes drum.csv and drum.png (default: next to this file).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENE = HERE / "scene.toml"
RP = 2e-3        # largest sphere radius [m]
EVERY_DEG = 4.0  # sampling interval [degrees of the drum]
STEADY_DEG = 48.0  # the steady window starts here [degrees]


def write_particles(path, rd=0.06, length=0.012, rp=RP, seed=1, packing=0.56):
    """particles.csv: spheres of radii uniform in [0.9, 1] rp [m] half filling a drum of radius rd
    [m] (axis z from 0 to length [m]): the lowest N points of a jittered hexagonal lattice (spacing
    2.1 rp), N from the settled packing fraction (0.56, measured in these drums) of half the
    drum's volume (geometry.packings.drum_half_fill, the drum tests' start)."""
    from granucond_fmu.geometry.packings import drum_half_fill

    x, r = drum_half_fill(rd, length, rp, seed, packing)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x", "y", "z", "radius"])
        w.writerows([*map(float, p), float(q)] for p, q in zip(x, r))


def surface_fit(p, rd):
    """(angle [deg], rms [m]) of the line through the highest sphere centre of each of 8 bins of x
    across [-0.6 rd, 0.6 rd]: the free surface's inclination (positive: rising towards -x) and the
    spheres' rms distance from it."""
    top = []
    edges = np.linspace(-0.6 * rd, 0.6 * rd, 9)
    for lo, hi in zip(edges[:-1], edges[1:]):
        k = np.flatnonzero((p[:, 0] >= lo) & (p[:, 0] < hi))
        if len(k):
            top.append(p[k[np.argmax(p[k, 1])], :2])
    top = np.array(top)
    c = np.polyfit(top[:, 0], top[:, 1], 1)
    rms = float(np.sqrt(np.mean((top[:, 1] - np.polyval(c, top[:, 0])) ** 2)))
    return -math.degrees(math.atan(c[0])), rms


def run(scene_path=SCENE, log=print):
    """Run the scene; rows of (turned [deg], t [s], angle from the centre of mass [deg], angle of
    the surface fit [deg], its rms [m], drive torque [N m], gravity moment M g x_cm [N m]), the
    number of spheres, and the final centres (N, 3) [m] and radii (N,) [m]."""
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation import Simulation

    if not (HERE / "particles.csv").is_file():
        write_particles(HERE / "particles.csv")
    scene = load_scene(scene_path)
    mesh = scene.meshes[0]
    w = abs(mesh.motion["angular_velocity"])
    rd = 0.06
    g = 9.81
    sim = Simulation(scene)
    sim.initialize()
    dem = sim.dem
    m = dem.m[np.argsort(dem.tag)]
    rows = []
    t, dt_s = 0.0, math.radians(EVERY_DEG) / w
    while t + dt_s <= sim.end_time + 1e-12:
        t += dt_s
        sim.advance(t)
        p = dem.positions()
        xc = m @ p / m.sum()
        ang_cm = math.degrees(math.atan2(-xc[0], -xc[1]))
        ang_fit, rms = surface_fit(p, rd)
        drive = -dem.mesh_torque(mesh.id)[2]
        moment = g * m.sum() * xc[0]
        rows.append((math.degrees(w * dem.time), dem.time, ang_cm, ang_fit, rms, drive, moment))
        log(f"{rows[-1][0]:6.1f} deg  t = {dem.time:.3f} s  angle {ang_cm:5.1f} (cm) "
            f"{ang_fit:5.1f} (fit) deg  drive {drive:.3e} N m  M g x_cm {moment:.3e} N m")
    return np.array(rows), dem.n, dem.positions(), dem.r[np.argsort(dem.tag)]  # radii, scene order


def plot(rows, n, png, runtime=None, final=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steady = rows[:, 0] >= STEADY_DEG
    fig = plt.figure(figsize=(11, 6.5))
    a1 = fig.add_subplot(2, 2, 1)
    a2 = fig.add_subplot(2, 2, 3, sharex=a1)
    a3 = fig.add_subplot(1, 2, 2)
    a1.plot(rows[:, 0], rows[:, 2], "o-", ms=3, label="from the centre of mass")
    a1.plot(rows[:, 0], rows[:, 3], "s", ms=3, alpha=0.6, label="line fit of the surface spheres")
    mean = rows[steady, 2].mean()
    a1.axhline(mean, color="k", lw=0.8, ls="--",
               label=f"steady mean {mean:.1f} deg (sd {rows[steady, 2].std():.1f})")
    a1.axvspan(STEADY_DEG, rows[-1, 0], color="0.92", zorder=0)
    a1.set_ylabel("free surface angle [deg]")
    a1.legend(fontsize=8, loc="lower right")
    a1.set_title(f"half-filled drum, {n} spheres, Fr = 1e-3" +
                 (f" ({runtime:.0f} s run)" if runtime else ""), fontsize=10)
    a2.plot(rows[:, 0], 1e3 * rows[:, 5], "o-", ms=3, label="drive torque")
    a2.plot(rows[:, 0], 1e3 * rows[:, 6], "-", label="bed's gravity moment M g x_cm")
    a2.set_xlabel("drum rotation [deg]")
    a2.set_ylabel("torque [mN m]")
    a2.legend(fontsize=8, loc="upper right")
    if final is not None:
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        p, r = final
        a3.add_collection(PatchCollection([Circle((a, b), q) for (a, b), q in zip(p[:, :2], r)],
                                          facecolor="tab:blue", edgecolor="none", alpha=0.25))
        rd = 0.06
        a3.add_patch(Circle((0, 0), rd, fill=False, color="k"))
        ang = math.radians(rows[-1, 2])
        u = np.array([math.cos(ang), -math.sin(ang)])  # along the surface, falling towards +x
        nrm = np.array([math.sin(ang), math.cos(ang)])  # its upward normal
        h = np.quantile(p[:, :2] @ nrm + r, 0.99)  # the surface's level along the normal [m]
        half = math.sqrt(max(rd * rd - h * h, 0.0))
        a3.plot(*np.array([h * nrm - u * half, h * nrm + u * half]).T, "k--", lw=0.8,
                label=f"surface at {rows[-1, 2]:.1f} deg (centre of mass)")
        a3.set_xlim(-1.05 * rd, 1.05 * rd)
        a3.set_ylim(-1.05 * rd, 1.05 * rd)
        a3.set_aspect("equal")
        a3.set_xlabel("x [m]")
        a3.set_ylabel("y [m]")
        a3.legend(fontsize=8, loc="upper right")
        a3.set_title(f"end state, t = {rows[-1, 1]:.2f} s (the drum turns clockwise)", fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main(outdir=None):
    out = Path(outdir) if outdir else HERE
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, n, x, r = run()
    runtime = time.perf_counter() - t0
    with open(out / "drum.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["turned_deg", "time_s", "angle_cm_deg", "angle_fit_deg", "fit_rms_m",
                    "drive_torque_Nm", "gravity_moment_Nm"])
        w.writerows(rows.tolist())
    plot(rows, n, out / "drum.png", runtime, (x, r))
    s = rows[:, 0] >= STEADY_DEG
    print(f"{n} spheres, {runtime:.0f} s: steady ({STEADY_DEG:g}-{rows[-1, 0]:.0f} deg) angle "
          f"{rows[s, 2].mean():.1f} +- {rows[s, 2].std():.1f} deg (centre of mass), "
          f"{rows[s, 3].mean():.1f} +- {rows[s, 3].std():.1f} deg (surface fit); drive torque / "
          f"gravity moment {rows[s, 5].mean() / rows[s, 6].mean():.4f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
