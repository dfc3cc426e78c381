"""What moves and what heats: the DEM engine of a scene's [simulation] (dem/interface.py
`DEMEngine`: the built-in engine or LAMMPS) and the heat transfer of a static bed, made from the
scene's settings."""

from __future__ import annotations

import warnings

import numpy as np

from granucond_fmu.geometry.contacts import wall_contacts
from granucond_fmu.geometry.mesh_contacts import TriMesh
from granucond_fmu.scene.schema import SIMULATION


def mesh_motion(m: dict):
    """dem.walls.MeshMotion of the checked keys of a [mesh.motion] table."""
    from granucond_fmu.dem.walls import MeshMotion

    return MeshMotion.from_table(m)


def heat_settings(scene):
    """thermal.conduction.HeatSettings of the scene's [enable_heat_transfer]."""
    from granucond_fmu.thermal.conduction import HeatSettings

    return HeatSettings.from_scene(scene)


def dem_settings(scene):
    """dem.engine.DEMSettings of the scene's [simulation]."""
    from granucond_fmu.dem.engine import DEMSettings

    return DEMSettings.from_table(scene.simulation)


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
    if scene.simulation.get("engine", SIMULATION["engine"].default) == "lammps":
        from granucond_fmu.dem.lammps_engine import LammpsDEM

        engine = LammpsDEM
    settings = dem_settings(scene)
    if user_log is None:
        return engine(scene, settings, motions=motions, heat=heat)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dem = engine(scene, settings, motions=motions, heat=heat)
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
