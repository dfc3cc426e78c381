"""A Simulation's saved state: its parts' own states composed into one data-only state file
(io/state_file.py: an .npz of arrays and a JSON header carrying the scene's hash).

Each part serializes itself (export_state -> (plain values, arrays); import_state from them): the
electrics (network, system solution, result, port basis, warm start), the re-solve policy, the
timeline, the energy ledger, the DEM engine and the heat transfer. This module only composes them
under the header's "sim" table, whose layout is the state file format of io/state_file.py (a file
of an earlier GranuCond of the same format version reads the same), and checks what belongs to no
part: the scene, the particle count, the time.
"""

from __future__ import annotations

import math

import numpy as np

from granucond_fmu.io import state_file


def _merge(plain: dict, arrays: dict, part: tuple[dict, dict]) -> None:
    p, a = part
    assert not (set(p) & set(plain)) and not (set(a) & set(arrays)), "state entries collide"
    plain.update(p)
    arrays.update(a)


def dumps(sim, extra: dict | None) -> bytes:
    """The state file of `sim` now; extra: plain JSON values stored with it."""
    sim.electrics.catch_up()  # first: it may account energy and set heat sources
    arrays: dict = {}
    plain = {"time": float(sim.time), "initialized": bool(sim.initialized),
             "timings": state_file.plain(sim.timings),
             "n_particles": int(len(sim.scene.particles.radius))}
    for part in sim.parts().values():
        _merge(plain, arrays, part.export_state())
    arrays["scene_x"] = np.asarray(sim.scene.particles.x, float)
    rc = sim.resistivity
    if rc is not None and rc.rho_solved is not None:
        arrays["rho_solved"] = np.asarray(rc.rho_solved, float)
    if sim.dem is not None:
        plain["dem"], dem_arrays = sim.dem.export_state()
        arrays.update({f"dem/{k}": a for k, a in dem_arrays.items()})
    heat = sim.dem.heat if sim.dem is not None else sim.heat
    if heat is not None:
        plain["heat"], heat_arrays = heat.export_state()
        arrays.update({f"heat/{k}": a for k, a in heat_arrays.items()})
    header = {"scene": sim.scene_hash, "sim": plain, "extra": state_file.plain(extra or {})}
    return state_file.dumps(header, arrays)


def loads(sim, blob: bytes, source: str) -> tuple[dict, dict]:
    """(the restored pieces by name, the extra values) of a state file of sim's scene; StateError
    naming `source` for one that cannot be restored (another scene or version, corrupt,
    truncated, missing entries, wrong shapes or dtypes). `sim` itself is not touched."""
    header, arrays = state_file.loads(blob, source)
    if header.get("scene") != sim.scene_hash:
        raise state_file.StateError(
            f"{source}: saved from another scene (scene hash {str(header.get('scene'))[:12]}"
            f"..., this scene's is {sim.scene_hash[:12]}...): continue it with the scene it "
            "was written by (only duration and the output intervals may change)")
    rd = state_file.Reader(arrays, source)
    d = header.get("sim")
    if not isinstance(d, dict):
        rd.fail("header has no 'sim' table")
    try:
        restored = _restore(sim, d, rd)
    except state_file.StateError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as e:
        # an inconsistent state that passed the entry checks: refused, never half applied
        rd.fail(f"inconsistent content ({type(e).__name__}: {e})")
    extra = header.get("extra", {})
    return restored, (state_file.from_plain(extra) if isinstance(extra, dict) else {})


def _restore(sim, d: dict, rd) -> dict:
    v = rd.value
    scene = sim.scene
    n = len(scene.particles.radius)
    if v(d, "n_particles", int, "sim") != n:
        rd.fail(f"{d['n_particles']} particles, the scene has {n}")
    out = sim.restored_parts()
    # one array: the scene's particle centres and the networks' x that were saved without one
    scene_x = rd.array("scene_x", "f", shape=(n, 3), dtype=float)
    out["electrics"].import_state(d, rd, scene_x)
    t = v(d, "time", float, "sim")
    if not math.isfinite(t):  # a NaN clock would never reach an end time
        rd.fail(f"Simulation time {t!r} s is not a finite number")
    out.update(time=t, initialized=v(d, "initialized", bool, "sim"),
               timings={str(a): float(b) for a, b in v(d, "timings", dict, "sim").items()},
               scene_x=scene_x)
    out["timeline"].import_state(d, rd)
    out["policy"].import_state(d, rd, n)
    rc = out["resistivity"]
    if rc is not None and rd.has("rho_solved"):
        rc.rho_solved = rd.array("rho_solved", "f", shape=(n,), dtype=float)
    dem, heat = _dynamics(sim, d, rd, out["initialized"], out["time"])
    out["ledger"].import_state(d, rd, dem, n)
    out["dem"], out["heat"] = dem, (heat if dem is None else None)
    return out


def _dynamics(sim, d: dict, rd, initialized: bool, t: float):
    """The DEM and the heat transfer of the state: fresh objects built from the scene, their
    arrays then replaced."""
    from granucond_fmu.simulation import dynamics
    from granucond_fmu.simulation.timeline import Timeline

    v = rd.value
    scene = sim.scene
    dem = heat = None
    if "dem" in d:
        if scene.is_static:
            rd.fail("holds a DEM, but the scene is static")
        dem = dynamics.make_dem(scene, Timeline([]), sim.user_log)
        dem.import_state(v(d, "dem", dict, "sim"), rd.sub("dem/"))
        heat = dem.heat
    elif not scene.is_static:
        if t > 0.0:
            # (at t = 0 a moving scene may have been solved without its DEM: solve())
            rd.fail(f"holds no DEM at t = {t!r} s, but the scene moves")
    elif initialized:
        heat = dynamics.make_static_heat(scene)
    if ("heat" in d) != (heat is not None):
        rd.fail("heat transfer state and scene disagree ([enable_heat_transfer])")
    if "heat" in d:
        heat.import_state(v(d, "heat", dict, "sim"), rd.sub("heat/"))
    return dem, heat
