"""The probes.csv row of a Simulation: its columns, from the Simulation's public API."""

from __future__ import annotations

import math

import numpy as np


def probe_row(sim) -> dict:
    """The probes.csv row: time, <mesh>.voltage/current (electrodes), <mesh>.fx/fy/fz/z (all
    meshes), electric_resistance [Ohm], joule_power [W], temperature_mean/max [K], solves."""
    row = {"time": sim.time}
    v, i = sim.mesh_values()
    for k, mid in enumerate(sim.electrode_ids):
        row[f"{mid}.voltage"] = float(v[k])
        row[f"{mid}.current"] = float(i[k])
    for m in sim.scene.meshes:
        if sim.dem is not None:
            f = sim.dem.mesh_force(m.id)
            z = float(sim.dem.mesh_position(m.id)[2])
        else:
            f = np.full(3, np.nan)
            z = float(np.asarray(m.triangles)[:, :, 2].mean())
        row[f"{m.id}.fx"], row[f"{m.id}.fy"], row[f"{m.id}.fz"] = (float(a) for a in f)
        row[f"{m.id}.z"] = z
    res = sim.result
    row["electric_resistance"] = (float(res.electric_resistance)
                                  if res is not None and res.electric_resistance is not None
                                  else math.nan)
    row["joule_power"] = float(res.joule_power) if res is not None else 0.0
    row["temperature_mean"], row["temperature_max"] = sim.temperature_stats()
    row["solves"] = sim.solves
    row["residual"] = float(res.state.residual) if res is not None else math.nan
    return row
