"""Writers of solved beds: particle properties and contact networks as CSV, the summary as JSON.

Column names follow the seed (`<id>_potential`, `electricHeating`, `pos`, `ids`,
`electricConductance`, `electricCurrent`); units are SI: m, V, W, S, A.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def _write_csv(path: Path, columns: dict, fmt: dict | None = None):
    names = list(columns)
    arrays = [np.asarray(columns[k]) for k in names]
    n = len(arrays[0]) if arrays else 0
    fmts = [(fmt or {}).get(k, "%.17g") for k in names]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        if n:
            table = np.empty((n, len(names)), dtype=object)
            for c, a in enumerate(arrays):
                table[:, c] = a
            np.savetxt(fh, table, delimiter=",", fmt=fmts)


def write_particles(path, scene, result):
    """particles.csv: id, x, y, z [m], radius [m], material, body, <id>_potential [V],
    electricHeating [W] (with heating)."""
    p = scene.particles
    n = len(p.radius)
    cid = scene.conductivity.id
    cols = {"id": np.arange(n), "x": p.x[:, 0], "y": p.x[:, 1], "z": p.x[:, 2],
            "radius": p.radius, "material": np.asarray(p.material, dtype=object),
            "body": np.arange(n) if p.body is None else p.body,
            f"{cid}_potential": result.particle_potential}
    if result.particle_heat is not None:
        cols["electricHeating"] = result.particle_heat
    _write_csv(Path(path), cols, {"id": "%d", "body": "%d", "material": "%s"})


def write_particle_contact_network(path, result):
    """particle_contact_network.csv: pos [m], ids (sphere i, j), electricConductance [S],
    electricCurrent [A] (absolute value, as the seed; signed_current from i to j beside it)."""
    net, st = result.network, result.state
    cols = {"pos_x": net.pos[:, 0], "pos_y": net.pos[:, 1], "pos_z": net.pos[:, 2],
            "id_i": net.pi, "id_j": net.pj, "electricConductance": net.G,
            "electricCurrent": np.abs(st.current), "signed_current": st.current}
    if result.pair_heat is not None:
        cols["electricHeating"] = result.pair_heat
    _write_csv(Path(path), cols, {"id_i": "%d", "id_j": "%d"})


def write_wall_contact_network(path, result):
    """wall_contact_network.csv: pos [m], ids (sphere, mesh), electricConductance [S],
    electricCurrent [A] (absolute; signed_current from the mesh into the sphere)."""
    net, st = result.network, result.state
    mesh = np.array(net.mesh_ids, dtype=object)[net.wm] if len(net.wm) else np.empty(0, object)
    cols = {"pos_x": net.wpos[:, 0], "pos_y": net.wpos[:, 1], "pos_z": net.wpos[:, 2],
            "id_particle": net.wp, "id_mesh": mesh, "electricConductance": net.wG,
            "electricCurrent": np.abs(st.wall_current), "signed_current": st.wall_current}
    if result.wall_heat is not None:
        cols["electricHeating"] = result.wall_heat
    _write_csv(Path(path), cols, {"id_particle": "%d", "id_mesh": "%s"})


def write_all(outdir, scene, result):
    """Write the three CSV files and summary.json into outdir; returns the paths written."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "particles.csv", out / "particle_contact_network.csv",
             out / "wall_contact_network.csv", out / "summary.json"]
    write_particles(paths[0], scene, result)
    write_particle_contact_network(paths[1], result)
    write_wall_contact_network(paths[2], result)
    paths[3].write_text(json.dumps(summary(result), indent=2) + "\n", encoding="utf-8")
    return paths


def _num(v):
    """JSON has no inf/NaN: they become null."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def floating_particles(result) -> int:
    """Conducting spheres without a path to a voltage electrode (insulating ones not counted)."""
    conducting = result.network.node_of_particle >= 0
    return int(np.isnan(result.particle_potential[conducting]).sum())


def summary(result) -> dict:
    """The `granucond solve --json` object."""
    st = result.state
    return {
        "meshes": {m: {"voltage": _num(st.mesh_voltage[k]), "current": _num(st.mesh_current[k])}
                   for k, m in enumerate(st.mesh_ids)},
        "electric_resistance": _num(result.electric_resistance),
        "joule_power": _num(result.joule_power),
        "heating_power": _num(result.heating_power),
        "floating_particles": floating_particles(result),
        "floating_clusters": int(st.floating_clusters),
        "probes": {k: ({m: _num(x) for m, x in v.items()} if isinstance(v, dict) else _num(v))
                   for k, v in result.probes.items()},
        "solver": {"method": st.method, "iterations": int(st.iterations),
                   "residual": _num(st.residual), "error_estimate": _num(st.error_estimate),
                   "power_balance": _num(st.power_balance),
                   "current_balance": _num(st.current_balance), "unknowns": int(st.n_unknowns)},
        "contacts": {"particle_particle": int(len(result.network.G)),
                     "particle_wall": int(len(result.network.wG))},
        "timings": {k: round(v, 6) for k, v in result.timings.items()},
    }
