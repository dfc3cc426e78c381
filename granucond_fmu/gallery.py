"""A gallery of analytic cases: scenes whose bed resistance is known in closed form.

Shared by the tests, the validation suite and the documentation. Each builder returns a validated
`Scene` (electrodes are plates from `mesh_primitives`) and, where one exists, the analytic answer.
Contact laws as in electrical_contact: overlap area, wire length = contact radius, so a contact of
radius a has G = pi a / (alpha rho).
"""

from __future__ import annotations

import math

import numpy as np

from granucond_fmu.geometry.primitives import plate
from granucond_fmu.geometry.packings import fcc_block, simple_cubic
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh, Particles, Scene,
                                 load_scene)

RHO_CU = 1.7e-8  # Ohm m, copper


def copper(name="copper", rho=RHO_CU, **kw) -> Material:
    return Material(name=name, specificElectricalResistance=rho, density=8900.0,
                    youngsModulus=1.1e11, poissonsRatio=0.34, thermalConductivity=400.0,
                    thermalCapacity=385.0, **kw)


def make_scene(x, radius, *, meshes, materials=None, material=None, interactions=None,
               body=None, alpha=1.0, beta=1.0, **conductivity) -> Scene:
    """A scene from arrays: centres x (N, 3) [m], radius (N,) or scalar [m], a list of Mesh, the
    materials (default: copper), the per-sphere material names (default: the first material) and
    conductivity keywords. Missing interactions are made for every pair with alpha and beta."""
    x = np.atleast_2d(np.asarray(x, float))
    r = np.broadcast_to(np.asarray(radius, float), (len(x),)).copy()
    materials = materials or [copper()]
    names = [m.name for m in materials]
    if material is None:
        mats = np.full(len(x), names[0], dtype=object)
    else:
        mats = np.broadcast_to(np.asarray(material, dtype=object), (len(x),)).copy()
    if interactions is None:
        interactions = [MaterialInteraction((a, b), contactResistancePrefactor=alpha,
                                            electricHeatingPrefactor=beta,
                                            coefficientRestitution=0.5, coefficientFriction=0.5)
                        for k, a in enumerate(names) for b in names[k:]]
    cond = ConductivitySettings(meshes=[m.id for m in meshes], **conductivity)
    return Scene(materials, interactions, list(meshes), Particles(x, r, mats, body), cond).validate()


def plate_mesh(mesh_id, z, size, *, center_xy=(0.0, 0.0), material="copper", voltage=None,
               current=None, n=1) -> Mesh:
    """A horizontal square plate electrode of edge `size` [m] at height z [m]."""
    tri = plate((center_xy[0], center_xy[1], z), size, size, "z", n=n)
    return Mesh(mesh_id, tri, material, voltage=voltage, current=current)


def contact_conductance_pair(r, delta, alpha=1.0, rho=RHO_CU):
    """G [S] of two equal spheres of radius r [m] overlapping by delta [m] (overlap area, contact
    radius length): a^2 = (4 r^2 - d^2)/4 with d = 2 r - delta."""
    d = 2 * r - delta
    a = math.sqrt((4 * r * r - d * d) / 4.0)
    return math.pi * a / (alpha * rho)


def contact_conductance_wall(r, delta, alpha=1.0, rho=RHO_CU):
    """G [S] of a sphere of radius r [m] pressed delta [m] into a plane: a^2 = r^2 - (r - delta)^2."""
    h = r - delta
    return math.pi * math.sqrt(r * r - h * h) / (alpha * rho)


def chain(n=10, r=0.5e-3, delta=2e-6, delta_wall=1e-6, voltage=1.0, lid_current=None, **kw):
    """n spheres stacked along z between a floor at 0 V and a lid (voltage, or current if given).

    Returns (scene, R) with the analytic resistance R = 2/G_wall + (n - 1)/G_pair [Ohm]."""
    z = r - delta_wall + np.arange(n) * (2 * r - delta)
    x = np.zeros((n, 3))
    x[:, 2] = z
    top = z[-1] + r - delta_wall
    size = 4 * r
    lid = (plate_mesh("lid", top, size, current=lid_current) if lid_current is not None
           else plate_mesh("lid", top, size, voltage=voltage))
    scene = make_scene(x, r, meshes=[plate_mesh("floor", 0.0, size, voltage=0.0), lid], **kw)
    alpha = kw.get("alpha", 1.0)
    R = (2.0 / contact_conductance_wall(r, delta_wall, alpha)
         + (n - 1) / contact_conductance_pair(r, delta, alpha))
    return scene, R


def cubic_lattice(nx=4, ny=3, nz=5, r=0.5e-3, delta=2e-6, voltage=1.0, **kw):
    """Simple-cubic lattice between floor (0 V) and lid; lateral contacts carry no current by
    symmetry, so R_bed = R_column / (nx ny) with R_column = 2/G_wall + (nz - 1)/G_pair, where the
    wall overlap equals delta/2 (the plates sit at half a spacing from the end centres)."""
    s = 2 * r - delta
    x = simple_cubic(nx, ny, nz, r, s)
    size = 2 * max(nx, ny) * s
    c = (nx * s / 2, ny * s / 2)
    meshes = [plate_mesh("floor", 0.0, size, center_xy=c, voltage=0.0),
              plate_mesh("lid", nz * s, size, center_xy=c, voltage=voltage)]
    scene = make_scene(x, r, meshes=meshes, **kw)
    alpha = kw.get("alpha", 1.0)
    Rcol = (2.0 / contact_conductance_wall(r, delta / 2, alpha)
            + (nz - 1) / contact_conductance_pair(r, delta, alpha))
    return scene, Rcol / (nx * ny)


def zero_current_bridge(r=0.5e-3, delta=1e-6, voltage=1.0):
    """floor (0 V) - sphere A - bridge plate (zero current) - sphere B - lid: the bridge carries the
    current from A to B. Returns (scene, R) with R = 4 / G_wall."""
    zA = r - delta
    zbridge = zA + r - delta
    zB = zbridge + r - delta
    zlid = zB + r - delta
    # side by side, 2.2 r apart: A and B touch only through the bridge
    x = np.array([[-1.1 * r, 0.0, zA], [1.1 * r, 0.0, zB]])
    size = 8 * r
    meshes = [plate_mesh("floor", 0.0, size, voltage=0.0), plate_mesh("bridge", zbridge, size),
              plate_mesh("lid", zlid, size, voltage=voltage)]
    return make_scene(x, r, meshes=meshes), 4.0 / contact_conductance_wall(r, delta)


def multisphere_dumbbell(r=0.5e-3, delta=1e-6, gap=0.2e-3, voltage=1.0):
    """Two spheres of one rigid body that do not touch each other, one on the floor, one under the
    lid: the body is one node, so R = 2 / G_wall."""
    z0 = r - delta
    z1 = z0 + 2 * r + gap
    x = np.array([[0.0, 0.0, z0], [0.0, 0.0, z1]])
    size = 4 * r
    meshes = [plate_mesh("floor", 0.0, size, voltage=0.0),
              plate_mesh("lid", z1 + r - delta, size, voltage=voltage)]
    return make_scene(x, r, meshes=meshes, body=np.array([7, 7])), 2.0 / contact_conductance_wall(
        r, delta)


def fcc_bed(n=2000, r=0.5e-3, spacing_ratio=0.999, jitter=0.3e-6, seed=1, voltage=1.0,
            contrast=1.0, fraction_b=0.3, polydisperse=0.0, **kw):
    """A perturbed FCC packing between floor (0 V) and lid, optionally with a second material B of
    resistivity rho_Cu / contrast on a random `fraction_b` of the spheres, and radii varied by
    +- polydisperse (relative). The plates press 1 um into the outer layers."""
    x = fcc_block(n, r, spacing_ratio, jitter, seed=seed)
    rng = np.random.default_rng(seed + 1)
    radius = np.full(len(x), r)
    if polydisperse:
        radius *= 1.0 + rng.uniform(-polydisperse, polydisperse, len(x))
    lo, hi = x.min(axis=0), x.max(axis=0)
    size = 2.0 * float(np.max(hi - lo)) + 4 * r
    c = 0.5 * (lo + hi)
    zlo = float(np.min(x[:, 2] - radius)) + 1e-6
    zhi = float(np.max(x[:, 2] + radius)) - 1e-6
    materials = [copper()]
    mats = None
    if contrast != 1.0:
        materials.append(copper("b", rho=RHO_CU / contrast))
        mats = np.where(rng.random(len(x)) < fraction_b, "b", "copper").astype(object)
    meshes = [plate_mesh("floor", zlo, size, center_xy=c[:2], voltage=0.0),
              plate_mesh("lid", zhi, size, center_xy=c[:2], voltage=voltage)]
    return make_scene(x, radius, meshes=meshes, materials=materials, material=mats, **kw)


def default_scene() -> Scene:
    """The built-in default scene, granucond_fmu/data/default_scene.toml (what `granucond run`
    and the README use): 2000 copper spheres of 0.32-0.38 mm radius poured into a ceramic die of
    5 mm radius onto a floor electrode at 0 V and compacted to 40 kPa by a servo lid electrode at
    50 mV, with electric heating and heat transfer (baths at 293.15 K), for 0.12 s."""
    from importlib.resources import files

    return load_scene(files("granucond_fmu") / "data" / "default_scene.toml")


def static_bed() -> Scene:
    """A static bed: about 2000 copper spheres of 0.5 mm radius in a perturbed FCC packing
    between a floor at 0 V and a lid at 1 mV, with electric heating (beta = 1); no DEM."""
    scene = fcc_bed(2000, jitter=1e-6, seed=11, voltage=1e-3, enable_electric_heating=True)
    scene.file = "<built-in default bed>"
    return scene
