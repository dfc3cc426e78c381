"""The cross-check cases: analytic networks, generated beds, electrode variants.

Sizes follow what ngspice 39 (Sparse 1.3, no KLU) can solve: its ordering fills badly on 3D
contact networks (measured here: see the README's scaling table), so 3D packings stay near 2e3
particles and the larger cases are chains, lattices and 2D networks.

Every builder returns a `Case` (validation.compare). `fast_cases()` is the CI subset (seconds in
total), `full_cases()` the whole suite. Packings "settled" without the DEM are perturbed FCC blocks
with large jitter and polydispersity (irregular coordination, some spheres lose all contacts).
"""

from __future__ import annotations

import math

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.simulation import Simulation

from .compare import Case


def from_scene(name, scene, family, analytic=None, note="", rshunt=None) -> Case:
    sim = Simulation(scene)
    sim.build()
    return Case(name, sim.network, list(sim.system.kinds), sim.electrode_values(), family=family,
                analytic=analytic, note=note, rshunt=rshunt, size=len(scene.particles.radius))


def series_resistance(net, pair_mask=None) -> float:
    """The resistance of a network that is one series path: the exactly rounded sum of 1/G of its
    contacts (math.fsum), the analytic series reduction of the network as exported."""
    G = net.G if pair_mask is None else net.G[pair_mask]
    return math.fsum(np.concatenate([1.0 / G, 1.0 / net.wG]).tolist())


# geometric analytic formulas (gallery) compute a^2 = r^2 - (r - delta)^2, which cancels: relative
# rounding ~ eps r / delta; the check against them allows 8 eps (2 r / delta) on top
def _geometry_tol(r, delta):
    return 8 * np.finfo(float).eps * 2 * r / delta


# --- analytic --------------------------------------------------------------------------------------
def chain(n=12, lid_current=None) -> Case:
    scene, R = gallery.chain(n=n, lid_current=lid_current)
    kind = "current electrode" if lid_current is not None else "chain"
    c = from_scene(f"chain {n}" + (" (lid current)" if lid_current else ""), scene, kind)
    c.analytic = {"R": series_resistance(c.net), "how": "series sum of 1/G",
                  "R_geometry": R, "tol_geometry": _geometry_tol(0.5e-3, 1e-6)}
    return c


def random_chain(n=1000, decades=3.0, seed=0) -> Case:
    """n nodes in series with log-uniform conductances over `decades`; floor 0 V, lid 1 V. The
    analytic resistance is the exactly rounded sum of 1/G (math.fsum)."""
    rng = np.random.default_rng(seed)
    g = 10.0 ** rng.uniform(0, decades, n + 1) * 1e3
    net = ContactNetwork.from_edges(n, ["floor", "lid"], ni=np.arange(n - 1), nj=np.arange(1, n),
                                    G=g[1:n], wn=[0, n - 1], wm=[0, 1], wG=[g[0], g[n]])
    R = math.fsum(1.0 / g)
    # exact potentials: partial series sums in longdouble (relative rounding ~1e-19 n)
    partial = np.cumsum(1.0 / g.astype(np.longdouble))
    phi = (partial / partial[-1])[:-1]
    return Case(f"random chain {n} ({decades:g} decades)", net, ["voltage", "voltage"],
                np.array([0.0, 1.0]), family="chain", analytic={"R": R, "phi": phi},
                note=f"G log-uniform over {decades:g} decades")


def lattice(nx=4, ny=3, nz=6) -> Case:
    scene, R = gallery.cubic_lattice(nx=nx, ny=ny, nz=nz)
    c = from_scene(f"cubic lattice {nx}x{ny}x{nz}", scene, "lattice")
    c.analytic = {"R_geometry": R, "tol_geometry": _geometry_tol(0.5e-3, 1e-6)}
    return c


def grid2d(nx=30, nz=30, decades=0.0, seed=0) -> Case:
    """A 2D square network nx x nz with log-uniform conductances over `decades` (0: uniform);
    the bottom row touches the floor (0 V), the top row the lid (1 V)."""
    rng = np.random.default_rng(seed)
    idx = np.arange(nx * nz).reshape(nz, nx)
    h = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)
    v = np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1)
    e = np.vstack([h, v])
    G = 1e4 * 10.0 ** rng.uniform(0, decades, len(e)) if decades else np.full(len(e), 1e4)
    wn = np.concatenate([idx[0], idx[-1]])
    wm = np.r_[np.zeros(nx, int), np.ones(nx, int)]
    wG = np.full(2 * nx, 1e4)
    net = ContactNetwork.from_edges(nx * nz, ["floor", "lid"], e[:, 0], e[:, 1], G, wn, wm, wG)
    R = None if decades else (2 / 1e4 + (nz - 1) / 1e4) / nx
    return Case(f"2D grid {nx}x{nz}" + (f" 1e{decades:g} spread" if decades else ""), net,
                ["voltage", "voltage"], np.array([0.0, 1.0]), family="2D network",
                analytic={"R": R} if R else None)


def zero_current_bridge() -> Case:
    scene, R = gallery.zero_current_bridge()
    c = from_scene("zero-current bridge", scene, "zero-current electrode")
    c.analytic = None  # three meshes: R is lid-floor, checked in the tests
    return c


def dumbbell() -> Case:
    scene, R = gallery.multisphere_dumbbell()
    c = from_scene("multisphere dumbbell", scene, "multisphere")
    c.analytic = {"R": series_resistance(c.net), "how": "series sum of 1/G",
                  "R_geometry": R, "tol_geometry": _geometry_tol(0.5e-3, 1e-6)}
    return c


def floating(rshunt=None) -> Case:
    """A 6-sphere chain plus two floating clusters (a touching triplet and a lone sphere)."""
    scene, R = gallery.chain(n=6)
    x = scene.particles.x
    r = float(scene.particles.radius[0])
    off = np.array([[10 * r, 0, 3 * r], [10 * r + 1.99 * r, 0, 3 * r],
                    [10 * r + 3.98 * r, 0, 3 * r], [-10 * r, 0, 3 * r]])
    scene = gallery.make_scene(np.vstack([x, off]), r, meshes=scene.meshes)
    name = "floating clusters" + (f" (rshunt {rshunt:g})" if rshunt else " (left out)")
    c = from_scene(name, scene, "floating clusters", rshunt=rshunt)
    c.analytic = {"R": series_resistance(c.net, c.net.pi < 6), "how": "series sum of 1/G",
                  "R_geometry": R, "tol_geometry": _geometry_tol(0.5e-3, 1e-6)}
    return c


# --- generated beds ----------------------------------------------------------------------------------
def fcc(n=500, seed=1, **kw) -> Case:
    scene = gallery.fcc_bed(n, seed=seed, **kw)
    return from_scene(f"FCC {n}", scene, "FCC lattice bed")


def settled(n=500, seed=3, contrast=1.0, lid_current=None, polydisperse=0.03, jitter=8e-6,
            spacing_ratio=0.995) -> Case:
    """A 'settled-like' bed: FCC with large jitter (8 um, against 2.5 um nominal overlap) and
    polydispersity (+-3 %), so coordination numbers vary and some spheres float. contrast: a
    second material with rho_Cu / contrast on 30 % of the spheres. lid_current: drive the lid
    with a current [A] instead of 1 V."""
    scene = gallery.fcc_bed(n, seed=seed, jitter=jitter, polydisperse=polydisperse,
                            spacing_ratio=spacing_ratio, contrast=contrast)
    if lid_current is not None:
        lid = scene.mesh_by_id("lid")
        lid.voltage, lid.current = None, lid_current
        scene = gallery.make_scene(scene.particles.x, scene.particles.radius, meshes=scene.meshes,
                                   materials=scene.materials, material=scene.particles.material)
    name = f"settled-like {n}"
    fam = "settled-like bed"
    if contrast != 1.0:
        name += f" contrast {contrast:.0e}"
        fam = "two-material bed"
    if polydisperse >= 0.05:
        fam = "polydisperse bed"
        name += f" poly {polydisperse:g}"
    if lid_current is not None:
        name += " (lid current)"
        fam = "current electrode"
    return from_scene(name, scene, fam)


def bed_with_zero_current_probe(n=500, seed=4) -> Case:
    """A settled-like bed with a third, zero-current plate pressed into one side (a voltage
    probe): its potential is an unknown and its Kirchhoff row says no net current."""
    scene = gallery.fcc_bed(n, seed=seed, jitter=8e-6, polydisperse=0.03, spacing_ratio=0.995)
    x, r = scene.particles.x, scene.particles.radius
    xs = float(np.max(x[:, 0] + r)) - 1e-6
    from granucond_fmu.geometry.primitives import plate
    from granucond_fmu.scene import Mesh

    c = x.mean(axis=0)
    h = 0.5 * float(np.ptp(x[:, 2]))
    tri = plate((xs, c[1], c[2]), h, h, "x", n=1)
    meshes = list(scene.meshes) + [Mesh("probe", tri, "copper")]
    scene = gallery.make_scene(x, r, meshes=meshes)
    return from_scene(f"settled-like {n} + zero-current probe", scene, "zero-current electrode")


def fast_cases():
    """The CI subset: every family once, sizes that ngspice solves in well under a second."""
    return [
        chain(12), chain(7, lid_current=2.5e-3), random_chain(2000, 6), lattice(4, 3, 6),
        grid2d(30, 30), grid2d(40, 40, decades=6), zero_current_bridge(), dumbbell(),
        floating(), floating(rshunt=1e6), fcc(300), settled(400), settled(400, polydisperse=0.08),
        settled(400, contrast=1e6), settled(400, contrast=1e12), settled(400, lid_current=1e-3),
        bed_with_zero_current_probe(300), dem_packing(200),
    ]


KNOWN_REFINE = ("1e5 nodes in series over 12 decades: GranuCond's direct solve + refinement does "
                "not reach the 1e-12 asked and says so (SolverError, error estimate ~1e-8 of the "
                "span) rather than return a wrong answer")


def _known(case, why):
    case.known = why
    return case


def full_builders():
    """The whole suite as zero-argument builders (so that a test can pick one without building all)."""
    return [
        lambda: chain(200), lambda: chain(200, lid_current=1e-2),
        lambda: random_chain(10_000, 6),
        lambda: random_chain(10_000, 12),
        lambda: _known(random_chain(100_000, 12), KNOWN_REFINE),
        lambda: lattice(10, 10, 10), lambda: lattice(20, 20, 5),
        lambda: grid2d(100, 100), lambda: grid2d(100, 100, decades=12),
        lambda: grid2d(140, 140, decades=3),
        zero_current_bridge, dumbbell, floating, lambda: floating(rshunt=1e3),
        lambda: fcc(1000), lambda: fcc(2000),
        lambda: settled(2000), lambda: settled(2000, polydisperse=0.08),
        lambda: settled(2000, contrast=1e3), lambda: settled(2000, contrast=1e6),
        lambda: settled(2000, contrast=1e9),
        lambda: settled(2000, contrast=1e12),
        lambda: settled(2000, lid_current=1e-3), lambda: bed_with_zero_current_probe(2000),
        lambda: dem_packing(1000), lambda: dem_packing(2000),
    ]


def full_cases():
    """The whole suite (minutes: dominated by ngspice on the 3D beds near 2e3 particles)."""
    return [b() for b in full_builders()]


def dem_scene(n=200, seed=5, duration=0.05, force=0.5, vmax=0.1, gain=1.0, extra="", E=1.0e6,
              timestep_fraction=0.1):
    """A bed made by the DEM (gallery.poured_box_toml): n polydisperse copper spheres (r 0.40-0.50
    mm, Young's modulus E [Pa] softened from 1.1e11) on a lattice in a box die, falling under
    gravity while a lid servo at 1 V presses them to `force` [N] (at most vmax [m/s], its gain);
    `extra` goes into [enable_electrical_conductivity]; the DEM step is timestep_fraction of
    the Rayleigh time."""
    from granucond_fmu.scene import parse_scene

    side = 1.05e-3 * math.ceil(math.sqrt(n / 6.0)) + 0.2e-3
    layers = math.ceil(n / max(1, int(side / 1.04e-3) ** 2))
    iz = 1.05e-3 * layers + 0.5e-3
    text = gallery.poured_box_toml(
        n=n, radius_min=0.40e-3, radius_max=0.50e-3, insert_half_width=side / 2,
        insert_height=iz, die_half_width=side / 2 + 0.1e-3, die_height=0.03, lid_z=iz + 0.3e-3,
        lid_size=side + 0.2e-3, lid_voltage=1.0,
        lid_motion=gallery.servo_motion_toml(target_force=force, max_velocity=vmax, gain=gain),
        duration=duration, seed=seed, timestep_fraction=timestep_fraction, youngs_modulus=E,
        conductivity=extra)
    return parse_scene(text)


def dem_packing(n=200, seed=5, duration=0.05) -> Case:
    """The network of a DEM-made bed at the end of its compaction (packings made by the DEM)."""
    sim = Simulation(dem_scene(n, seed, duration))
    sim.advance(duration)
    sim.build()
    return Case(f"DEM-made bed {n}", sim.network, list(sim.system.kinds), sim.electrode_values(),
                family="DEM packing", note=f"settled and compacted by the DEM for {duration} s",
                size=n)
