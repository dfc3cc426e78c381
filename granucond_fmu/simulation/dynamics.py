"""What moves and what heats: the DEM engine of a scene's [simulation] (dem/interface.py
`DEMEngine`: the built-in engine or LAMMPS) and the heat transfer of a static bed, made from the
scene's settings."""

from __future__ import annotations

import warnings

import numpy as np

from granucond_fmu.geometry.contacts import wall_contacts
from granucond_fmu.geometry.mesh_contacts import TriMesh


def mesh_motion(m: dict):
    """dem.walls.MeshMotion of the checked keys of a [mesh.motion] table."""
    from granucond_fmu.dem.walls import MeshMotion

    return MeshMotion(kind=m["kind"], velocity=tuple(m["velocity"]),
                      direction=tuple(m["direction"]), amplitude=m["amplitude"],
                      frequency=m["frequency"], phase=m["phase"], target_force=m["target_force"],
                      target_pressure=m["target_pressure"], area=m["area"],
                      max_velocity=m["max_velocity"], gain=m["gain"], axis=tuple(m["axis"]),
                      angular_velocity=m["angular_velocity"],
                      center=None if m["center"] is None else tuple(m["center"]))


def heat_settings(scene):
    """thermal.conduction.HeatSettings of the scene's [enable_heat_transfer]."""
    from granucond_fmu.thermal.conduction import HeatSettings

    ht = scene.heat_transfer
    c = scene.conductivity
    return HeatSettings(initial_temperature=ht["initial_temperature"],
                        mesh_temperature={m.id: m.temperature for m in scene.meshes
                                          if m.temperature is not None},
                        contact_area=c.contact_area, area_correction=c.use_heat_conduction_area,
                        interval=ht["interval"])


def dem_settings(scene):
    """dem.engine.DEMSettings of the scene's [simulation]."""
    from granucond_fmu.dem.engine import DEMSettings

    s = scene.simulation
    return DEMSettings(dt=s["timestep"], dt_fraction=s["timestep_fraction"],
                       gravity=tuple(s["gravity"]), skin=s["skin"],
                       periodic=tuple(s["periodic"]),
                       box_lo=tuple(s["box_lo"]) if s["box_lo"] else None,
                       box_hi=tuple(s["box_hi"]) if s["box_hi"] else None,
                       tsuji=s["tsuji"])


def make_dem(scene, timeline, user_log=None):
    """The DEM of the scene as it starts, of its [simulation] engine (engine.DEM, or
    lammps_engine.LammpsDEM for engine = "lammps"); the motions that start later go to the
    timeline. user_log: gets the DEM's warnings (a time step above the stable limit) as one line
    each instead of Python warnings with a source line."""
    from granucond_fmu.dem.engine import DEM

    motions = {}
    for m in scene.meshes:
        if m.motion is None:
            continue
        if m.motion["start"] > 0.0:
            timeline.add_motion(m.motion["start"], m.id, m.motion)
        else:
            motions[m.id] = mesh_motion(m.motion)
    heat = heat_settings(scene) if scene.heat_transfer is not None else None
    engine = DEM
    if scene.simulation.get("engine", "granucond") == "lammps":
        from granucond_fmu.dem.lammps_engine import LammpsDEM

        engine = LammpsDEM
    if user_log is None:
        return engine(scene, dem_settings(scene), motions=motions, heat=heat)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dem = engine(scene, dem_settings(scene), motions=motions, heat=heat)
    for w in caught:
        user_log(f"granucond: warning: {w.message}")
    return dem


def make_static_heat(scene):
    """Heat transfer of a bed that does not move, or None without [enable_heat_transfer]."""
    if scene.heat_transfer is None:
        return None
    from granucond_fmu.thermal.conduction import HeatTransfer

    return HeatTransfer(scene, heat_settings(scene))


def connect_static_heat(heat, scene, pairs) -> None:
    """Give a static bed's heat transfer its contacts: the pairs, and the wall contacts of every
    heat-bath mesh, an electrode or not (a heated die wall exchanges heat as the electrodes do)."""
    p = scene.particles
    baths = heat.bath_ids
    walls = wall_contacts(p.x, p.radius, [TriMesh(np.asarray(scene.mesh_by_id(m).triangles,
                                                             float)) for m in baths])
    heat.set_contacts(pairs, walls, mesh_ids=baths)
