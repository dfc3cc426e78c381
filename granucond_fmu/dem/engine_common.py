"""What both DEM engines (engine.DEM, the built-in one, and lammps_engine.LammpsDEM) share: the
scene's checks when an engine is built, the blow-up limit, and the `EngineCommon` methods the
Simulation calls on either."""

from __future__ import annotations

import numpy as np

from granucond_fmu.errors import SceneError, closest

# A step that moves a sphere (or a mesh) by more than this fraction of the smallest radius is a
# blow-up (`DEM._check_blowup`): a resolved contact takes tens of steps to build its overlap, a few
# per mille of the radius, so such a step has already lost the contact physics. Measured at chunk
# ends: at most 0.01 on the default scene, 0.08 on the test and validation scenes; the default scene
# at timestep = 1e-4 s (7 x its stable limit) passes 0.5 at t = 0.008 s.
BLOWUP_STEP_FRACTION = 0.5

EPS = float(np.finfo(float).eps)  # 2^-52: float64 rounds to within EPS / 2, relative


def sphere_materials(scene):
    """(names, mat, rho, E, nu): the materials the spheres use (names, in order of first use),
    each sphere's index into scene.materials (mat (N,) int64), and per scene material its density
    [kg/m^3], Young's modulus [Pa] and Poisson's ratio (0 for materials no sphere uses).
    SceneError for an unknown material or one without the density the DEM needs."""
    p = scene.particles
    midx = scene.material_index()
    all_names = [m.name for m in scene.materials]
    pmat = np.asarray(p.material, dtype=object)
    names = list(dict.fromkeys(pmat.tolist()))
    for nm_ in names:
        if nm_ not in midx:
            raise SceneError(f"unknown particle material {nm_!r}", key="material", value=nm_,
                             hint=closest(nm_, all_names))
    mat = np.array([midx[a] for a in pmat], np.int64)
    rho, E, nu = (np.zeros(len(all_names)) for _ in range(3))
    for k, m in enumerate(scene.materials):
        if m.name in names:
            if m.density is None:
                raise SceneError(f"material {m.name!r} has no density, which the DEM needs",
                                 key="density", value=None)
            rho[k], E[k], nu[k] = m.density, m.youngsModulus, m.poissonsRatio
    return names, mat, rho, E, nu


def verlet_skin(skin, r) -> float:
    """The Verlet skin [m]: the setting, or 0.2 of the mean radius r [m] (1e-4 m without spheres);
    SceneError unless > 0."""
    out = float(skin) if skin is not None else 0.2 * float(r.mean()) if len(r) else 1e-4
    if not out > 0:
        raise SceneError(f"skin must be > 0 [m], got {out!r}", key="skin", value=out)
    return out


def periodic_box(settings):
    """(periodic (3,) bool, box_lo (3,) [m] or None, box_hi (3,) [m] or None) of DEMSettings;
    SceneError when a periodic axis has no box."""
    periodic = np.asarray(settings.periodic, bool).reshape(3)
    if not periodic.any():
        return periodic, None, None
    if settings.box_lo is None or settings.box_hi is None:
        raise SceneError("periodic axes need box_lo and box_hi [m]", key="box_lo",
                         value=settings.box_lo)
    return periodic, np.asarray(settings.box_lo, float), np.asarray(settings.box_hi, float)


def check_motion_ids(motions: dict, ids: list) -> None:
    """SceneError for a motion given to a mesh id the scene does not have."""
    for mid in motions:
        if mid not in ids:
            raise SceneError(f"motion for unknown mesh id {mid!r}", key="motions", value=mid,
                             hint=closest(mid, ids))



class EngineCommon:
    """What either engine offers the Simulation alike (its scene, its heat dem.heat, a
    thermal.conduction.HeatTransfer or None, its saved state's header): one copy for engine.DEM
    and LammpsDEM."""

    def _mesh_order(self, mesh_order, ids: list) -> list:
        """The mesh ids `contacts(mesh_order)` indexes its wall contacts by: "electrodes"
        (scene.conductivity.meshes, what build_network expects), "scene" (ids, the scene's mesh
        list) or a list of mesh ids (the heat baths); SceneError otherwise."""
        if mesh_order == "electrodes":
            return list(self.scene.conductivity.meshes) if self.scene.conductivity else []
        if mesh_order == "scene":
            return list(ids)
        if isinstance(mesh_order, (list, tuple)) and all(m in ids for m in mesh_order):
            return list(mesh_order)
        raise SceneError(f"mesh_order must be 'electrodes', 'scene' or a list of mesh ids, got "
                         f"{mesh_order!r}", key="mesh_order", value=mesh_order)

    def update_scene(self) -> None:
        """Write the current centres into scene.particles.x (for a new electric solve)."""
        self.scene.particles.x = self.positions()

    def set_joule_heat(self, q) -> None:
        """Heat sources [W] per particle (scene order), overwriting the last ones."""
        if self.heat is None:
            raise SceneError("heat sources need heat transfer: construct the DEM with heat=",
                             key="enable_heat_transfer", value=None)
        self.heat.set_sources(q)

    def thermal_energy(self) -> float:
        """Total thermal energy sum m c T [J] (heat transfer on)."""
        return self.heat.thermal_energy() if self.heat is not None else 0.0

    def temperatures(self) -> np.ndarray:
        """Particle temperatures (N,) [K] (heat transfer on)."""
        return self.heat.T.copy()

    def _check_saved(self, plain: dict, reader) -> None:
        """Refuse (reader.fail) a saved DEM state of another sphere count or time step [s], with
        a step or build count that is not an integer >= 0, or a clock [s] that is not its step
        count times dt (the engines keep time = steps * dt, one rounded product: a saved clock
        further than one rounding, eps/2 |steps dt|, from it was not written by them)."""
        value = reader.value
        if value(plain, "n", int, "dem") != self.n:
            reader.fail(f"the DEM has {plain['n']} spheres, the scene {self.n}")
        dt = value(plain, "dt", float, "dem")
        if dt != self.dt:
            reader.fail(f"DEM time step {dt!r} s, the scene's is {self.dt!r} s")
        steps = reader.number("sim.dem.steps", value(plain, "steps", int, "dem"), lo=0,
                              why="the DEM's step count is not an integer >= 0")
        reader.number("sim.dem.n_builds", value(plain, "n_builds", int, "dem"), lo=0,
                      why="the DEM's neighbour-list build count is not an integer >= 0")
        t = value(plain, "time", float, "dem")
        grid = steps * dt
        reader.check("sim.dem.time", t, abs(t - grid) <= EPS / 2 * grid,
                     f"the DEM's clock [s] is not its {steps} steps of {dt!r} s ({grid!r} s)")
