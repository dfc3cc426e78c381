"""The bed of a Simulation now as plain arrays (io.snapshot.Snapshot, SI units), for the run's frame
writers, from the Simulation's public API."""

from __future__ import annotations

import numpy as np

from granucond_fmu.io.snapshot import ContactLines, Snapshot


def snapshot(sim) -> Snapshot:
    """The DEM's positions and velocities (a static bed: the scene's positions, zero velocities),
    the radii, the potentials of the last solve (NaN before it), the Joule heat per sphere with
    electric heating (zero before the first solve), the temperatures (None without heat
    transfer), the last solve's contact networks as lines (None before it; the network's
    positions when it keeps them, else the current ones) and the meshes' triangles where they are
    now, in scene order."""
    scene, dem, res = sim.scene, sim.dem, sim.result
    x = dem.positions() if dem is not None else np.asarray(scene.particles.x)
    n = len(x)
    potential = res.particle_potential if res is not None else np.full(n, np.nan)
    heat = None
    if scene.conductivity.enable_electric_heating:
        heat = (res.particle_heat if res is not None and res.particle_heat is not None
                else np.zeros(n))
    temperature = sim.temperatures()
    v = dem.velocities() if dem is not None else np.zeros((n, 3))
    pairs = walls = None
    if res is not None:
        net, st = res.network, res.state
        xs = net.x if net.x is not None else x
        pairs = ContactLines(xs[net.pi], xs[net.pj],
                             np.stack([net.pi, net.pj], axis=1).astype(np.int64), net.G,
                             st.current)
        walls = ContactLines(xs[net.wp], net.wpos,
                             np.stack([net.wp, net.wm], axis=1).astype(np.int64), net.wG,
                             st.wall_current)
    meshes = dem.trimeshes() if dem is not None else None
    tris = ([m.triangles for m in meshes] if meshes is not None
            else [np.asarray(m.triangles) for m in scene.meshes])
    return Snapshot(time=sim.time, positions=x, velocities=v,
                    radius=np.asarray(scene.particles.radius),
                    potential_name=f"{scene.conductivity.id}_potential", potential=potential,
                    heat=heat, temperature=temperature, particle_contacts=pairs,
                    wall_contacts=walls, meshes=tris)
