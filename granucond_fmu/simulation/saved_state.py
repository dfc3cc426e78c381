"""A Simulation's saved state: its parts' own states composed into one data-only state file
(io/state_file.py: an .npz of arrays and a JSON header carrying the scene's hash).

Each part serializes itself (export_state -> (plain values, arrays); import_state from them): the
electrics (network, system solution, result, port basis, warm start), the re-solve policy, the
timeline, the energy ledger, the DEM engine and the heat transfer. This module only composes them
under the header's "sim" table, whose layout is the state file format of io/state_file.py (a file
of an earlier GranuCond of the same format version reads the same), and checks what belongs to no
part: the scene, the particle count, the time.

Every value is checked, not only its type and shape: each part checks its own fields against their
physical range (finite positions, temperatures > 0, counts >= 0, a DEM clock of steps * dt), and
this module checks the parts against each other and the Simulation's clock (`_check_clocks`: the
DEM's step count is the one the Simulation's time makes, the heat transfer's clock that of its
last step, the energy ledger's clocks not ahead of the time). A refusal is one StateError
"<file>: <field> = <value>: <why>", and nothing of the Simulation is touched before every check
has passed.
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
    except (KeyError, TypeError, ValueError, IndexError, OverflowError) as e:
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
    scene_x = rd.finite("scene_x", rd.array("scene_x", "f", shape=(n, 3), dtype=float),
                        what="a finite position [m]")
    # a NaN clock would never reach an end time, a huge one would write its rows there
    t = rd.number("sim.time", v(d, "time", float, "sim"), lo=0.0,
                  why="the Simulation's time [s] is not a finite number >= 0")
    out["electrics"].import_state(d, rd, scene_x)
    timings = {str(a): rd.number(f"sim.timings.{a}", b, lo=0.0, why="not a duration [s] >= 0")
               for a, b in v(d, "timings", dict, "sim").items()}
    out.update(time=float(t), initialized=v(d, "initialized", bool, "sim"), timings=timings,
               scene_x=scene_x)
    _restore_timeline(out["timeline"], d, rd, t, [m.id for m in scene.meshes])
    out["policy"].import_state(d, rd, n)
    rc = out["resistivity"]
    if rc is not None and rd.has("rho_solved"):
        rc.rho_solved = rd.finite("rho_solved", rd.array("rho_solved", "f", shape=(n,),
                                                         dtype=float),
                                  lo=0.0, lo_open=True, what="a resistivity [Ohm m]")
    dem, heat = _dynamics(sim, d, rd, out["initialized"], out["time"])
    out["ledger"].import_state(d, rd, dem, n)
    _check_clocks(out, rd, dem, heat)
    out["dem"], out["heat"] = dem, (heat if dem is None else None)
    return out


def _restore_timeline(timeline, d: dict, rd, t: float, meshes: list) -> None:
    """Restore the timeline and check it against the time t [s]: the [[modify]] entries applied
    so far (mod_next of them) lie at or before t, the pending motions start at finite times
    >= 0 on meshes of the scene (`meshes`: their ids)."""
    timeline.import_state(d, rd)
    done = timeline.modifications[:timeline.next]
    if done and not done[-1]["time"] <= t + _RESOLUTION * max(1.0, t):
        rd.check("sim.mod_next", timeline.next, False,
                 f"[[modify]] #{timeline.next} at t = {done[-1]['time']!r} s is counted as done, "
                 f"but the time is {t!r} s")
    for j, (tm, mesh, _) in enumerate(timeline.pending):
        rd.number(f"sim.pending_motions[{j}][0]", tm, lo=0.0,
                  why="the start time [s] of a motion is not a finite number >= 0")
        rd.check(f"sim.pending_motions[{j}][1]", mesh, mesh in meshes,
                 "not a mesh of the scene")


# the Simulation's time resolution (Simulation.advance: two times within it are the same time)
_RESOLUTION = 1e-12
# a heat transfer's clock is a float sum of its steps (HeatTransfer.step: time += dt), of relative
# error at most (N - 1) eps / 2 after N steps (Higham, sec. 4.2); 1e-6 holds for N < 9e9 steps
_SUM_ROUNDING = 1e-6


def _check_clocks(out: dict, rd, dem, heat) -> None:
    """The clocks of the restored parts against the Simulation's time t [s] (out["time"]): the
    DEM's step count is floor(t / dt + 1e-6), the count Simulation.advance steps to (so a state
    the Simulation wrote holds it exactly); the heat transfer's clock is that of its last step
    (every `interval` DEM steps, or t itself for a static bed); the energy ledger has accounted
    up to t at most; the re-solve policy's counters are not ahead of the DEM's."""
    t = out["time"]
    ahead = _RESOLUTION * max(1.0, t)  # [s]
    if dem is not None:
        q = t / dem.dt + 1e-6
        rd.check("sim.time", t, math.isfinite(q) and dem.steps == math.floor(q),
                 f"not the time of the DEM's clock: its {dem.steps} steps of {dem.dt!r} s end "
                 f"at {dem.time!r} s, and the Simulation's time lies within one step after it")
    if heat is not None and dem is None:  # a static bed's heat transfer advances with the time
        rd.check("sim.time", t, abs(heat.time - t) <= _SUM_ROUNDING * t,
                 f"not the heat transfer's clock, sim.heat.time = {heat.time!r} s")
    elif heat is not None:  # a heat step every `interval` DEM steps
        k = heat.settings.interval
        want = (dem.steps - dem.steps % k) * dem.dt
        rd.check("sim.heat.time", heat.time, abs(heat.time - want) <= _SUM_ROUNDING * want,
                 f"the heat transfer's clock [s] is not the time of its last step, {want!r} s "
                 f"(every {k} DEM steps)")
    ledger = out["ledger"]
    for name, x in (("clock", ledger.clock), ("owed_clock", ledger.owed_clock)):
        rd.number(f"sim.energy.{name}", x, lo=0.0, hi=t + ahead,
                  why=f"the energy ledger's clock [s] is not in [0, t = {t!r} s]")
    for name in ("electric", "joule_heat"):
        rd.number(f"sim.energy.{name}", getattr(ledger, name),
                  why="the energy [J] is not a finite number")
    if ledger.thermal_start is not None:
        rd.number("sim.energy.thermal_start", ledger.thermal_start, lo=0.0,
                  why="the thermal energy [J] is not a finite number >= 0")
    if ledger.owed is not None:
        rd.finite("energy/owed", ledger.owed, what="a finite heat [J]")
    pol = out["policy"]
    rd.number("sim.builds_solved", pol.builds_solved, lo=0,
              hi=dem.n_builds if dem is not None else math.inf,
              why="not a count >= 0 of the DEM's neighbour-list builds")
    if pol.steps_solved is not None:
        rd.number("sim.steps_solved", pol.steps_solved, lo=0,
                  hi=dem.steps if dem is not None else math.inf,
                  why="not a count >= 0 of the DEM's steps")
    sig = pol.signature_solved  # (touching pairs, touching wall contacts, hash of the set)
    if sig is not None:
        rd.check("sim.signature_solved", sig, isinstance(sig, tuple) and len(sig) == 3 and all(
            isinstance(c, int) and not isinstance(c, bool) for c in sig) and min(sig[:2]) >= 0,
            "not a contact signature (two counts >= 0 and a hash)")
    if pol.x_solved is not None:
        rd.finite("x_solved", pol.x_solved, what="a finite position [m]")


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
