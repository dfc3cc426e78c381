"""The gallery of scenes shared by the tests, the validation suite, the examples, the benchmarks
and the FMU build; one definition each.

* The default scene (`default_scene`): the copper compaction die of data/default_scene.toml, what
  every command runs without a scene file.
* Analytic cases (`chain`, `cubic_lattice`, `zero_current_bridge`, `multisphere_dumbbell`): Python
  `Scene`s with plate electrodes (`geometry.primitives`) and, where one exists, the bed
  resistance in closed form; contact laws as in `network.electrical_contact` (overlap area, wire
  length = contact radius: a contact of radius a has G = pi a / (alpha rho)). `fcc_bed` and
  `static_bed` are perturbed FCC packings without a closed form.
* Scene files (TOML text, or written to a folder with their meshes and particles): the seed's two
  examples (`seed_example_toml`, `write_seed_example`), the small copper bed of the FMU tests
  (`small_copper_bed_toml`), copper plates over a particle CSV (`plates_scene_toml`), the DEM's
  poured box die (`poured_box_toml`, `servo_motion_toml`), the FCC block in a die of the softened-
  modulus study (`fcc_die_toml`) and the static bed as a file (`write_static_bed`).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from granucond_fmu.geometry.primitives import plate
from granucond_fmu.geometry.packings import fcc_block, simple_cubic
from granucond_fmu.geometry.stl import write_stl
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                 Particles, Scene, load_scene)

RHO_CU = 1.7e-8  # Ohm m, copper


def copper(name="copper", rho=RHO_CU, **kw) -> Material:
    return Material(name=name, specificElectricalResistance=rho, density=8900.0,
                    youngsModulus=1.1e11, poissonsRatio=0.34, thermalConductivity=400.0,
                    thermalCapacity=385.0, **kw)


def make_scene(x, radius, *, meshes, materials=None, material=None, interactions=None,
               body=None, alpha=1.0, beta=1.0, box=None, **conductivity) -> Scene:
    """A scene from arrays: centres x (N, 3) [m], radius (N,) or scalar [m], a list of Mesh, the
    materials (default: copper), the per-sphere material names (default: the first material) and
    conductivity keywords. Missing interactions are made for every pair with alpha and beta.
    box: (lo, hi, periodic) of a periodic box ([particles] periodic, box_lo, box_hi)."""
    x = np.atleast_2d(np.asarray(x, float))
    r = np.broadcast_to(np.asarray(radius, float), (len(x),)).copy()
    materials = materials or [copper()]
    names = [m.name for m in materials]
    if material is None:
        # fill(), not np.full: np.full makes one str object per sphere (63 B each, 0.6 GB at 1e7)
        mats = np.empty(len(x), dtype=object)
        mats.fill(names[0])
    else:
        mats = np.broadcast_to(np.asarray(material, dtype=object), (len(x),)).copy()
    if interactions is None:
        interactions = [MaterialInteraction((a, b), contactResistancePrefactor=alpha,
                                            electricHeatingPrefactor=beta,
                                            coefficientRestitution=0.5, coefficientFriction=0.5)
                        for k, a in enumerate(names) for b in names[k:]]
    cond = ConductivitySettings(meshes=[m.id for m in meshes], **conductivity)
    scene = Scene(materials, interactions, list(meshes), Particles(x, r, mats, body), cond)
    if box is not None:
        scene.box = {"box_lo": [float(v) for v in box[0]], "box_hi": [float(v) for v in box[1]],
                     "periodic": [bool(v) for v in box[2]]}
    return scene.validate()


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


def _bed_plates(x, radius, r):
    """The plates of a bed: centre (x, y) [m], edge [m] (twice the bed's extent + 4 r), floor and
    lid heights [m] pressing 1 um into the lowest and highest spheres."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    size = 2.0 * float(np.max(hi - lo)) + 4 * r
    c = 0.5 * (lo + hi)
    zlo = float(np.min(x[:, 2] - radius)) + 1e-6
    zhi = float(np.max(x[:, 2] + radius)) - 1e-6
    return c[:2], size, zlo, zhi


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
    c, size, zlo, zhi = _bed_plates(x, radius, r)
    materials = [copper()]
    mats = None
    if contrast != 1.0:
        materials.append(copper("b", rho=RHO_CU / contrast))
        mats = np.empty(len(x), dtype=object)  # two shared str objects, not one per sphere
        mats.fill("copper")
        mats[rng.random(len(x)) < fraction_b] = "b"
    meshes = [plate_mesh("floor", zlo, size, center_xy=c, voltage=0.0),
              plate_mesh("lid", zhi, size, center_xy=c, voltage=voltage)]
    return make_scene(x, radius, meshes=meshes, materials=materials, material=mats, **kw)


# --- periodic cells: the effective conductivity in closed form -----------------------------------
# A Bravais lattice of equal spheres (radius R, nearest-neighbour distance d = 2R - delta, contact
# radius a, a^2 = R^2 - d^2/4) with Z touching neighbours: every node is a centre of inversion, so
# the fluctuation vanishes and sigma_eff = (1/V) sum_e G b b^T; cubic symmetry makes the sum over the
# N Z / 2 contacts of the cell (N Z d^2 / 6) I. With N/V = 3 phi / (4 pi R^3) (phi = N 4/3 pi R^3 / V,
# overlaps counted twice) and sigma_s = 1/rho:
#     sigma_eff / sigma_s = rho G Z d^2 phi / (8 pi R^3) = phi Z a / (pi R) x f,
# f = rho G d^2 / (8 a R^2), the wire-law factor, per wire length:
#     l = a (contact radius, G = pi a / (alpha rho)):          f = pi d^2 / (8 alpha R^2)  (-> pi/(2 alpha))
#     l = d (use_central_distance, G = pi a^2 / (alpha d rho)): f = pi a d / (8 alpha R^2)
# Holm's constriction G = 2 a / rho gives f = d^2 / (4 R^2) -> 1: phi Z a / (pi R) is Holm's law at
# d = 2R, reached by the wire law with alpha = pi/2 and l = a.
LATTICES = {  # cubic cell edge / d, basis (fractions of the cell), Z
    "sc": (1.0, [[0, 0, 0]], 6),
    "bcc": (2.0 / math.sqrt(3.0), [[0, 0, 0], [0.5, 0.5, 0.5]], 8),
    "fcc": (math.sqrt(2.0), [[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]], 12),
}


def wire_law_factor(a, d, R, alpha=1.0, central=False, model="wire") -> float:
    """f in sigma_eff/sigma_s = phi Z a/(pi R) f for a cubic lattice (see LATTICES' comment);
    model "holm": Holm's constriction G = 2a/rho, f = d^2/(4 R^2)."""
    if model == "holm":
        return d * d / (4.0 * R * R)
    if central:
        return math.pi * a * d / (8.0 * alpha * R * R)
    return math.pi * d * d / (8.0 * alpha * R * R)


def lattice_points(kind, cells, d):
    """Centres (N, 3) [m] of `cells`^3 (an int) or nx x ny x nz (a 3-tuple) cubic cells of
    lattice `kind` (sc, bcc, fcc) with nearest-neighbour distance d [m], a quarter cell in from
    the origin; and the cell edge [m]."""
    edge_ratio, basis, _ = LATTICES[kind]
    ac = edge_ratio * d
    ijk = np.stack(np.meshgrid(*[np.arange(c) for c in np.broadcast_to(cells, 3)],
                               indexing="ij"), -1).reshape(-1, 3)
    x = (ijk[:, None, :] + np.asarray(basis, float)[None]).reshape(-1, 3) * ac + 0.25 * ac
    return x, ac


def periodic_lattice(kind="sc", cells=4, r=0.5e-3, delta=2e-6, alpha=1.0, central=False,
                     model="wire"):
    """A periodic cell of `cells`^3 cubic cells of lattice `kind` (sc | bcc | fcc) of copper spheres
    of radius r [m] overlapping their Z nearest neighbours by delta [m], no electrodes, with the
    contact law `model` (contact_resistance_model: wire, with alpha and central, or holm). Returns
    (scene, sigma) with the closed form sigma_eff = sigma_s phi Z a/(pi R) f [S/m] (an isotropic
    tensor)."""
    d = 2 * r - delta
    x, ac = lattice_points(kind, cells, d)
    L = cells * ac
    law = {} if model == "wire" else {"contact_resistance_model": model}
    scene = make_scene(x, r, meshes=[], alpha=alpha, use_central_distance=central,
                       box=([0.0] * 3, [L] * 3, [True] * 3), **law)
    N, V = len(x), L ** 3
    phi = N * 4.0 / 3.0 * math.pi * r ** 3 / V
    a = math.sqrt(r * r - d * d / 4.0)
    Z = LATTICES[kind][2]
    f = wire_law_factor(a, d, r, alpha, central, model)
    return scene, phi * Z * a / (math.pi * r) * f / RHO_CU


def periodic_bcc_slab(nx=3, ny=2, nz=3, r=0.5e-3, delta=2e-6, delta_wall=1e-6, voltage=1.0,
                      periodic=True):
    """A BCC slab of nx x ny x nz cubic cells, periodic along x and y, between a floor (0 V) and a
    lid plate pressing delta_wall [m] into the lowest and highest of its 2 nz layers of n = nx ny
    spheres. In the periodic cell every sphere of a layer is equivalent (one potential per layer),
    with 4 contacts to the layer above: R = 2 / (n G_wall) + (2 nz - 1) / (4 n G_pair).
    periodic=False: the same spheres without the box (the contacts across the sides missing: a
    larger R). Returns (scene, R) [Ohm]."""
    d = 2 * r - delta
    x, ac = lattice_points("bcc", (nx, ny, nz), d)
    zlo = float(x[:, 2].min()) - r + delta_wall
    zhi = float(x[:, 2].max()) + r - delta_wall
    c = (nx * ac / 2, ny * ac / 2)
    size = 2 * max(nx, ny) * ac
    meshes = [plate_mesh("floor", zlo, size, center_xy=c, voltage=0.0),
              plate_mesh("lid", zhi, size, center_xy=c, voltage=voltage)]
    box = ([0.0, 0.0, zlo - r], [nx * ac, ny * ac, zhi + r], [True, True, False])
    scene = make_scene(x, r, meshes=meshes, box=box if periodic else None)
    n = nx * ny
    R = 2.0 / (n * contact_conductance_wall(r, delta_wall)) + (2 * nz - 1) / (
        4 * n * contact_conductance_pair(r, delta))
    return scene, R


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


# --- scene files (TOML text) ----------------------------------------------------------------------
# The copper scenes that the tests, the validation, the examples and the FMU build read as files.
# Each function returns the text of one scene file in the layout of a hand-written one (one key a
# line, tables in the order material, interaction, meshes, particles, conductivity), so that a test
# can edit one line of it and compute that line's number from the text.


def toml_number(x: float) -> str:
    """A float as TOML writes it by hand: the shortest round-trip repr with the exponent's leading
    zeros dropped (1e-05 -> 1e-5, 1.7e-08 -> 1.7e-8)."""
    return re.sub(r"e([+-]?)0*(\d)", r"e\1\2", repr(float(x)))


def _electrode_bc(voltage: float | None, current: float | None) -> str:
    """The boundary-condition line of an electrode: `voltage = V` [V] or `current = I` [A]."""
    if (voltage is None) == (current is None):
        raise ValueError(f"an electrode has a voltage or a current, not voltage={voltage!r} and "
                         f"current={current!r}")
    return f"voltage = {toml_number(voltage)}" if current is None else \
        f"current = {toml_number(current)}"


def _copper_material(name="copper", *, density=8900.0, softened_youngs_modulus=None,
                     mechanics=True, thermal=True) -> str:
    """A [[material]] table of copper: rho = 1.7e-8 Ohm m; with mechanics its density [kg/m^3],
    Young's modulus 1.1e11 Pa (or softened_youngs_modulus [Pa], with the stiff 1.1e11 Pa as the
    original for the contact-area correction) and Poisson's ratio 0.34; with thermal
    k = 400 W/(m K) and c = 385 J/(kg K)."""
    lines = ["[[material]]", f'name = "{name}"']
    if mechanics:
        lines.append(f"density = {toml_number(density)}")
        if softened_youngs_modulus is None:
            lines.append("youngsModulus = 1.1e11")
        else:
            lines += [f"youngsModulus = {toml_number(softened_youngs_modulus)}",
                      "youngsModulusOriginal = 1.1e11"]
        lines.append("poissonsRatio = 0.34")
    lines.append("specificElectricalResistance = 1.7e-8")
    if thermal:
        lines += ["thermalConductivity = 400.0", "thermalCapacity = 385.0"]
    return "\n".join(lines) + "\n"


def _interaction(a="copper", b="copper", *, alpha=1.0, beta=None, restitution=None,
                 friction=None, rolling_friction=None) -> str:
    """A [[material_interaction]] table: contact resistance prefactor alpha (None: an insulating
    pair, no electric keys), electric heating prefactor beta, restitution, friction and rolling
    friction coefficients (None: left out, the scene's defaults)."""
    lines = ["[[material_interaction]]", f'materials = ["{a}", "{b}"]']
    for key, value in (("contactResistancePrefactor", alpha), ("electricHeatingPrefactor", beta),
                       ("coefficientRestitution", restitution), ("coefficientFriction", friction),
                       ("coefficientRollingFriction", rolling_friction)):
        if value is not None:
            lines.append(f"{key} = {toml_number(value)}")
    return "\n".join(lines) + "\n"


def _simulation(duration, *, gravity=-9.81, seed=None, timestep_fraction=None,
                output_interval=None, vtk_interval=None) -> str:
    """A [simulation] table: duration [s], gravity along z [m/s^2], the insertion seed, the DEM
    step as a fraction of the Rayleigh time, the output intervals [s] (None: left out)."""
    lines = ["[simulation]", f"duration = {toml_number(duration)}",
             f"gravity = [0.0, 0.0, {toml_number(gravity)}]"]
    for key, value in (("timestep_fraction", timestep_fraction), ("seed", seed),
                       ("output_interval", output_interval), ("vtk_interval", vtk_interval)):
        if value is not None:
            lines.append(f"{key} = {value if isinstance(value, int) else toml_number(value)}")
    return "\n".join(lines) + "\n"


def plates_scene_toml(*, floor="floor.stl", lid="lid.stl", particles="particles.csv",
                      lid_voltage: float | None = 100.0, lid_current: float | None = None,
                      beta=1.0, friction=0.5, electrical_only=False, heating=False,
                      floor_temperature: float | None = None, heat_transfer=False,
                      calculate_resistance=False, header="") -> str:
    """A static copper bed between two STL plates: the spheres of the particle CSV `particles`
    (copper: rho = 1.7e-8 Ohm m, 8900 kg/m^3, E = 1.1e11 Pa, nu = 0.34, k = 400 W/(m K),
    c = 385 J/(kg K)) between the mesh `floor` at 0 V and the mesh `lid` at lid_voltage [V] (or
    fed lid_current [A]); copper-copper contacts alpha = 1, beta, restitution 0.5 and `friction`.

    electrical_only: the material has only its resistivity and the interaction only alpha and
    beta. heating: enable_electric_heating; floor_temperature [K]: the floor is a heat bath;
    heat_transfer: [enable_heat_transfer] from 293.15 K; calculate_resistance: an R_bed probe.
    No [simulation]: the bed does not move. File names are written as given (relative ones are
    relative to the scene file); `header` (comment lines) opens the text."""
    interaction = (_interaction(beta=beta) if electrical_only else
                   _interaction(beta=beta, restitution=0.5, friction=friction))
    bath = f"temperature = {toml_number(floor_temperature)}\n" if floor_temperature else ""
    text = (header + _copper_material(mechanics=not electrical_only, thermal=not electrical_only)
            + "\n" + interaction + f"""
[[mesh]]
id = "floor"
file = "{floor}"
material = "copper"
voltage = 0.0
{bath}
[[mesh]]
id = "lid"
file = "{lid}"
material = "copper"
{_electrode_bc(lid_voltage, lid_current)}

[particles]
file = "{particles}"
material = "copper"

[enable_electrical_conductivity]
id = "conductivity"
meshes = ["floor", "lid"]
""")
    if heating:
        text += 'enable_electric_heating = "yes"\n'
    if calculate_resistance:
        text += ('\n[[calculate]]\nid = "R_bed"\ntype = "electric_resistance"\n'
                 'meshes = ["lid", "floor"]\n')
    if heat_transfer:
        text += "\n[enable_heat_transfer]\ninitial_temperature = 293.15\n"
    return text


SEED_N = 500  # spheres in the seed's examples
MAKE_EXAMPLES = "examples/make_examples.py"  # the script that writes them into the repository
SEED_RADIUS = 0.5e-3  # m, their radius
SEED_PRESS = 1e-6  # m, how far the seed's plates press into the outer layers

# the seed's two examples (enable_electrical_conductivity manual page): what each shows, its lid
# line in the seed's own syntax, its lid boundary condition (voltage [V], current [A])
SEED_EXAMPLES = {
    "seed_voltage": ("voltage boundary condition on both meshes", "voltage 100.0", (100.0, None)),
    "seed_current": ("current boundary on the lid, voltage boundary on the floor", "current 1e-5",
                     (None, 1e-5)),
}


def seed_bed():
    """The seed's 500-sphere bed: centres (N, 3) [m] of a perturbed FCC packing (spacing 0.999 of
    the diameter, +- 0.3 um jitter, seed 1), radii (N,) [m] all 0.5 mm, and its plates: (centre
    (x, y) [m], edge [m], floor height [m], lid height [m]), pressing 1 um into the outer layers."""
    x = fcc_block(SEED_N, SEED_RADIUS, spacing_ratio=0.999, jitter=0.3e-6, seed=1)
    r = np.full(len(x), SEED_RADIUS)
    lo, hi = x.min(axis=0), x.max(axis=0)
    c = 0.5 * (lo + hi)
    size = 2.0 * float(np.max(hi - lo)) + 4 * SEED_RADIUS
    z_floor = float(np.min(x[:, 2] - r)) + SEED_PRESS
    z_lid = float(np.max(x[:, 2] + r)) - SEED_PRESS
    return x, r, ((float(c[0]), float(c[1])), size, z_floor, z_lid)


def write_seed_bed(folder) -> list[Path]:
    """Write the seed's bed into folder: floor.stl and lid.stl (ASCII STL, square plates) and
    particles.csv (x, y, z, radius [m]). Deterministic. Returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    x, r, (c, size, z_floor, z_lid) = seed_bed()
    write_stl(folder / "floor.stl", plate((c[0], c[1], z_floor), size, size, "z"), binary=False,
              name="floor")
    write_stl(folder / "lid.stl", plate((c[0], c[1], z_lid), size, size, "z", flip=True),
              binary=False, name="lid")
    np.savetxt(folder / "particles.csv", np.column_stack([x, r]), delimiter=",",
               header="x,y,z,radius", comments="", fmt="%.12g")
    return [folder / "floor.stl", folder / "lid.stl", folder / "particles.csv"]


def seed_example_toml(name: str) -> str:
    """The scene file of one of the seed's two examples (SEED_EXAMPLES: "seed_voltage", floor 0 V
    and lid 100 V; "seed_current", floor 0 V and 1e-5 A fed into the lid): the seed's bed of
    `seed_bed` in floor.stl, lid.stl and particles.csv, with an R_bed probe."""
    if name not in SEED_EXAMPLES:
        raise KeyError(f"no seed example {name!r}; the examples are {sorted(SEED_EXAMPLES)}")
    what, lid_seed, (voltage, current) = SEED_EXAMPLES[name]
    header = f"""# The seed's example: {what}
#   mesh id floor file meshes/floor.stl voltage 0.0
#   mesh id lid file meshes/lid.stl {lid_seed}
#   enable_electrical_conductivity id conductivity meshes {{floor,lid}}
# A perturbed FCC bed of {SEED_N} copper spheres of radius 0.5 mm; written by {MAKE_EXAMPLES}.

"""
    return plates_scene_toml(lid_voltage=voltage, lid_current=current, calculate_resistance=True,
                             header=header)


def write_seed_example(folder, name: str) -> list[Path]:
    """Write the seed's example `name` (see seed_example_toml) into folder: the bed's files and
    scene.toml. Returns the paths."""
    folder = Path(folder)
    written = write_seed_bed(folder)
    (folder / "scene.toml").write_text(seed_example_toml(name), encoding="utf-8")
    return written + [folder / "scene.toml"]


def small_copper_bed_toml(bed_folder, *, heat=True, lid_voltage=0.01,
                          floor_temperature: float | None = 293.15) -> str:
    """The small static copper bed: the seed's 500 spheres (floor.stl, lid.stl and particles.csv
    of bed_folder, e.g. examples/seed_voltage or one written by write_seed_bed, referred to by
    absolute path) between the floor at 0 V and the lid at lid_voltage [V], with electric
    heating; heat=True adds heat transfer from 293.15 K with the floor a heat bath at
    floor_temperature [K] (None: no bath)."""
    bed = Path(bed_folder).resolve()
    return plates_scene_toml(
        floor=str(bed / "floor.stl"), lid=str(bed / "lid.stl"),
        particles=str(bed / "particles.csv"), lid_voltage=lid_voltage, heating=True,
        floor_temperature=floor_temperature if heat else None, heat_transfer=heat,
        header="# the small static copper bed (granucond_fmu.gallery.small_copper_bed_toml)\n")


def poured_box_toml(*, n, radius_min, radius_max, insert_half_width, insert_height,
                    die_half_width, die_height, lid_z, lid_size, lid_voltage, duration, seed,
                    lid_motion="", material="copper", youngs_modulus=1.0e6, thermal=False,
                    beta=None, floor_temperature: float | None = None, heating=False,
                    conductivity="", heat_interval: int | None = None, extra="",
                    timestep_fraction=None, output_interval=None, vtk_interval=None) -> str:
    """Copper spheres poured by the DEM into a box die: n spheres of radius uniform in
    [radius_min, radius_max] [m] on a lattice (gap 0.02 mm) in the box |x|, |y| <=
    insert_half_width, 0 <= z <= insert_height [m], falling under gravity (9.81 m/s^2) into an
    open-top box |x|, |y| <= die_half_width, 0 <= z <= die_height [m], the floor electrode at 0 V
    (its walls belong to it), under a square plate lid of edge lid_size [m] at height lid_z [m] at
    lid_voltage [V], moved by the [mesh.motion] text `lid_motion`.

    Copper (named `material`): rho = 1.7e-8 Ohm m, 8960 kg/m^3, Young's modulus youngs_modulus
    [Pa] softened from 1.1e11 (the contact-area correction), nu = 0.34; thermal: k = 400 W/(m K)
    and c = 385 J/(kg K). Contacts: alpha = 1, beta (None: left out), restitution 0.3, friction
    0.4, rolling friction 0.1. floor_temperature [K]: the floor is a heat bath; heating: electric
    heating; heat_interval: [enable_heat_transfer] from 293.15 K every that many DEM steps.
    `conductivity` is added to [enable_electrical_conductivity], `extra` at the end (e.g.
    [[modify]] tables). [simulation]: duration [s], seed, timestep_fraction, output intervals."""
    m, w, d = material, toml_number(insert_half_width), toml_number(die_half_width)
    bath = f"\ntemperature = {toml_number(floor_temperature)}" if floor_temperature else ""
    text = (_simulation(duration, seed=seed, timestep_fraction=timestep_fraction,
                        output_interval=output_interval, vtk_interval=vtk_interval) + "\n"
            + _copper_material(m, density=8960.0, softened_youngs_modulus=youngs_modulus,
                               thermal=thermal) + "\n"
            + _interaction(m, m, beta=beta, restitution=0.3, friction=0.4, rolling_friction=0.1)
            + f"""
[[mesh]]
id = "floor"
type = "box"
lo = [-{d}, -{d}, 0.0]
hi = [{d}, {d}, {toml_number(die_height)}]
open_top = true
material = "{m}"
voltage = 0.0{bath}

[[mesh]]
id = "lid"
type = "plate"
center = [0.0, 0.0, {toml_number(lid_z)}]
size = [{toml_number(lid_size)}, {toml_number(lid_size)}]
flip = true
material = "{m}"
voltage = {toml_number(lid_voltage)}
{lid_motion}

[[insertion]]
region = "box"
lo = [-{w}, -{w}, 0.0]
hi = [{w}, {w}, {toml_number(insert_height)}]
method = "lattice"
count = {n}
material = "{m}"
distribution = "uniform"
radius_min = {toml_number(radius_min)}
radius_max = {toml_number(radius_max)}
gap = 0.02e-3

[enable_electrical_conductivity]
meshes = ["floor", "lid"]
""")
    if heating:
        text += 'enable_electric_heating = "yes"\n'
    text += conductivity + "\n"
    if heat_interval is not None:
        text += ("\n[enable_heat_transfer]\ninitial_temperature = 293.15\n"
                 f"interval = {heat_interval}\n")
    return text + extra + "\n"


def servo_motion_toml(*, target_force, max_velocity, gain=None) -> str:
    """A [mesh.motion] table: a servo pressing along -z towards target_force [N] at most
    max_velocity [m/s], with its gain (None: the default)."""
    text = (f'[mesh.motion]\nkind = "servo"\ntarget_force = {toml_number(target_force)}\n'
            f"max_velocity = {toml_number(max_velocity)}\n")
    return text + (f"gain = {toml_number(gain)}\n" if gain is not None else "")


def fcc_die_toml(particles_csv, lo, hi, *, youngs_modulus, area_correction, force, max_velocity,
                 duration) -> str:
    """An FCC block in an insulating die, pressed without gravity: the copper spheres of
    particles_csv (bounding box lo..hi (3,) [m]; rho = 1.7e-8 Ohm m, 8960 kg/m^3, nu = 0.34,
    Young's modulus youngs_modulus [Pa] softened from 1.1e11, frictionless) on a floor plate at
    0 V twice the block's width, in an open-top ceramic box (nu = 0.22, 3900 kg/m^3) 1 mm below
    and 2 mm above the block, under a lid plate 0.99 of its width at 1 V pressed by a servo
    (gain 1) towards `force` [N] at most max_velocity [m/s], for duration [s].
    area_correction: use_heat_conduction_area (contact areas of the stiff copper)."""
    E = repr(float(youngs_modulus))
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    wide, narrow = 2 * (hi[0] - lo[0]), 0.99 * (hi[0] - lo[0])
    return (_simulation(duration, gravity=0.0) + "\n"
            + f"""[[material]]
name = "copper"
density = 8960.0
youngsModulus = {E}
youngsModulusOriginal = 1.1e11
poissonsRatio = 0.34
specificElectricalResistance = 1.7e-8

[[material]]
name = "ceramic"
density = 3900.0
youngsModulus = {E}
poissonsRatio = 0.22

""" + _interaction(restitution=0.3, friction=0.0) + "\n"
            + _interaction("copper", "ceramic", alpha=None, restitution=0.3, friction=0.0)
            + f"""
[[mesh]]
id = "floor"
type = "plate"
center = [{cx}, {cy}, {lo[2]}]
size = [{wide}, {wide}]
material = "copper"
voltage = 0.0

[[mesh]]
id = "die"
type = "box"
lo = [{lo[0]}, {lo[1]}, {lo[2] - 1e-3}]
hi = [{hi[0]}, {hi[1]}, {hi[2] + 2e-3}]
open_top = true
material = "ceramic"

[[mesh]]
id = "lid"
type = "plate"
center = [{cx}, {cy}, {hi[2]}]
size = [{narrow}, {narrow}]
flip = true
material = "copper"
voltage = 1.0

""" + servo_motion_toml(target_force=force, max_velocity=max_velocity, gain=1.0) + f"""
[particles]
file = "{particles_csv}"
material = "copper"

[enable_electrical_conductivity]
meshes = ["floor", "lid"]
use_heat_conduction_area = "{'yes' if area_correction else 'no'}"
""")


def write_static_bed(folder) -> Path:
    """Write static_bed() as a scene file: folder/particles.csv (its 2048 centres and radii [m],
    to the last bit) and folder/scene.toml (the same copper and contacts, the floor at 0 V and the
    lid at 1 mV as generated plates, electric heating). Returns the scene path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    scene = static_bed()
    x, radius = scene.particles.x, scene.particles.radius
    np.savetxt(folder / "particles.csv", np.column_stack([x, radius]), delimiter=",",
               header="x,y,z,radius", comments="", fmt="%.17g")
    c, size, zlo, zhi = _bed_plates(x, radius, float(radius.max()))
    plates = "".join(f"""
[[mesh]]
id = "{name}"
type = "plate"
center = [{toml_number(c[0])}, {toml_number(c[1])}, {toml_number(z)}]
size = [{toml_number(size)}, {toml_number(size)}]
material = "copper"
voltage = {toml_number(v)}
""" for name, z, v in (("floor", zlo, 0.0), ("lid", zhi, 1e-3)))
    text = ("# gallery.static_bed() as a scene file (gallery.write_static_bed)\n"
            + _copper_material() + "\n"
            + _interaction(beta=1.0, restitution=0.5, friction=0.5) + plates + """
[particles]
file = "particles.csv"
material = "copper"

[enable_electrical_conductivity]
id = "conductivity"
meshes = ["floor", "lid"]
enable_electric_heating = "yes"
""")
    (folder / "scene.toml").write_text(text)
    return folder / "scene.toml"
