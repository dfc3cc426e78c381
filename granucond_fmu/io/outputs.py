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


def effective_conductivity_summary(scene, eff) -> dict:
    """What `granucond solve --effective-conductivity --json` prints, from an
    electrics.homogenization.EffectiveConductivity `eff` of the scene's periodic cell: the tensor
    sigma_eff [S/m], its eigenvalues and principal axes, the bulk conductivity 1/rho [S/m] of the
    best-conducting conducting material (named: for a mixture the ratio refers to it) and the
    ratios to it, the volume fraction phi (sum of 4/3 pi r^3 over the cell volume, overlaps
    counted twice), the mean coordination Z (2 contacts / conducting spheres), the contacts, the
    fraction of conducting nodes in clusters that wrap around the cell, and the solver's checks."""
    p = scene.particles
    r = np.asarray(p.radius, float)
    mats = np.asarray(p.material, dtype=object)
    conducting = scene.conducting_materials()
    is_cond = np.array([m in conducting for m in mats.tolist()], bool)
    vol = 4.0 / 3.0 * math.pi * r ** 3
    rho = {m.name: m.specificElectricalResistance for m in scene.materials
           if m.name in conducting and m.specificElectricalResistance is not None}
    best = min(rho, key=rho.get) if rho else None
    s_bulk = 1.0 / rho[best] if best is not None else math.nan
    sigma = np.asarray(eff.sigma, float)
    lo, hi, _ = scene.periodic_cell()
    n_cond = int(is_cond.sum())
    return {
        "effective_conductivity": sigma.tolist(),
        "eigenvalues": np.asarray(eff.eigenvalues, float).tolist(),
        "eigenvectors": np.asarray(eff.eigenvectors, float).T.tolist(),
        "bulk_material": best,
        "bulk_conductivity": s_bulk,
        "ratio_to_bulk": (sigma / s_bulk).tolist(),
        "eigenvalue_ratio": (np.asarray(eff.eigenvalues, float) / s_bulk).tolist(),
        "volume_fraction": float(vol.sum()) / eff.volume,
        "conducting_volume_fraction": float(vol[is_cond].sum()) / eff.volume,
        "coordination": 2.0 * eff.n_contacts / n_cond if n_cond else 0.0,
        "contacts": int(eff.n_contacts),
        "particles": int(len(r)),
        "conducting_particles": n_cond,
        "percolating_fraction": eff.wrapping_nodes / eff.n_nodes if eff.n_nodes else 0.0,
        "box": {"lo": np.asarray(lo).tolist(), "hi": np.asarray(hi).tolist(),
                "side": (np.asarray(hi) - np.asarray(lo)).tolist(), "volume": eff.volume},
        "solver": {"method": eff.method, "iterations": eff.iterations,
                   "residual": float(eff.residual), "flux_mismatch": float(eff.flux_mismatch)},
    }
