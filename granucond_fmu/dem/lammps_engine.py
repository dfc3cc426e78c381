"""`LammpsDEM`: the scene's spheres moved by LAMMPS (GRANULAR), behind the built-in DEM's interface.

    dem = LammpsDEM(scene, DEMSettings(...), motions={"lid": MeshMotion("servo", ...)}, heat=...)
    dem.step(1000)
    dem.mesh_force("lid"), dem.positions(), dem.contacts()

LAMMPS gets the input of lammps_setup.setup_lines (the same contact law, time step and skin as the
built-in DEM, the same spheres from a data file, one region wall per mesh) and advances in runs of
steps (`run n pre no post no`); between runs GranuCond gathers the positions (atom id = scene
index + 1), moves the meshes (region displacement variables), and reads the wall forces. Everything
else stays in GranuCond: the contacts are found by its own search of the gathered positions
(geometry/contacts.pair_contacts, wall_contacts on the scene's triangles translated by the mesh
offsets), so the network of a LAMMPS run is the one GranuCond builds from the same positions; the
pairs come from a Verlet list of candidates within the skin (dem/verlet_contacts.py, rebuilt when a
sphere has moved skin/2), which gives pair_contacts' result to the last bit for a distance test
per chunk. The heat steps are heat_stepping.step_with_heat's, as for the built-in DEM.

A servo mesh moves at a constant velocity through each run of SERVO_INTERVAL steps, computed
(walls.MeshMotion's law) from the wall force LAMMPS reports at the end of the previous run; the
built-in DEM updates it every step. Velocity and oscillation motions are exact functions of the
step, as in the built-in DEM.

Saved state (restart files, FMU states): GranuCond's arrays plus LAMMPS's own restart file
(`write_restart`, its binary data as one uint8 array), which holds the pair and wall contact
histories; a restored engine starts a new LAMMPS instance from it (`read_restart`) and checks the
spheres against the saved positions. Not restored: the velocity of a moving region in the first
step after the restart, which LAMMPS takes from the change of its displacement since the step
before, which the new instance has not seen (that one step's wall damping sees a resting wall).

All talk to LAMMPS goes through lammps_runtime.Handle (gathers in atom-id order, global values of
computes), so the engine runs the same under mpirun.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
import time

import numpy as np

from granucond_fmu.dem import lammps_setup
from granucond_fmu.dem.engine_common import (BLOWUP_STEP_FRACTION, EngineCommon,
                                             check_motion_ids, periodic_box, sphere_materials,
                                             verlet_skin)
from granucond_fmu.dem.heat_stepping import step_with_heat
from granucond_fmu.dem.timestep import choose_dt, step_limits
from granucond_fmu.dem.verlet_contacts import VerletContacts
from granucond_fmu.dem.walls import FIXED, OSCILLATION, SERVO, VELOCITY, MeshMotion
from granucond_fmu.errors import GranuCondError, SceneError, closest
from granucond_fmu.geometry.contacts import WallContacts, wall_contacts
from granucond_fmu.geometry.mesh_contacts import TriMesh

# steps per LAMMPS run while a servo moves: its velocity follows the wall force once a run (the
# built-in DEM: every step); 10 steps of the default die's 7.48e-6 s move its lid at most
# 0.25 m/s x 7.5e-5 s = 19 um, 6 % of the smallest radius, between two corrections (at full
# speed, far from the bed; near its target the servo moves slowly)
SERVO_INTERVAL = 10

STATE_ENGINE = "lammps"


class LammpsDEM(EngineCommon):
    """The scene's DEM run by LAMMPS (see the module docstring). settings: engine.DEMSettings."""

    def __init__(self, scene, settings=None, motions: dict | None = None, heat=None):
        from granucond_fmu.dem import lammps_runtime
        from granucond_fmu.dem.engine import DEMSettings

        s = settings or DEMSettings()
        self.settings = s
        self.scene = scene
        lammps_setup.check_scene(scene)
        p = scene.particles
        x = np.ascontiguousarray(p.x, float).reshape(-1, 3)
        n = len(x)
        if n == 0:
            raise SceneError("engine = \"lammps\" needs at least one sphere", key="particles",
                             value=0)
        r = np.ascontiguousarray(p.radius, float).reshape(n)
        pmat = np.asarray(p.material, dtype=object)
        _, mat, rho_m, E_m, nu_m = sphere_materials(scene)
        rho, E, nu = rho_m[mat], E_m[mat], nu_m[mat]
        self.n = n
        self.r = r.copy()
        self.rho = rho
        self.m = rho * 4.0 / 3.0 * np.pi * r ** 3
        self.I = 0.4 * self.m * r * r
        self.t_rayleigh, self.dt_limit = step_limits(r, rho, E, nu, s.characteristic_velocity)
        self.dt = choose_dt(s.timestep, s.timestep_fraction, r, rho, E, nu,
                            s.characteristic_velocity)
        self.skin = verlet_skin(s.skin, r)
        self.g = np.asarray(s.gravity, float).reshape(3)
        self.periodic, box_lo, box_hi = periodic_box(s)
        self._cell = (box_lo, box_hi, self.periodic.copy()) if self.periodic.any() else None
        # the pair candidates' list of `contacts` (its box is _cell; bench.dem_lammps counts its
        # builds)
        self.verlet = VerletContacts(self.r, self.skin, self._cell)
        types = lammps_setup.contact_sets(scene, s.tsuji).types
        self._type = np.array([types.index(a) + 1 for a in pmat], np.int64)
        # --- meshes (translation only, as walls.MeshSet) ---
        motions = dict(motions or {})
        self.mesh_ids = [m.id for m in scene.meshes]
        check_motion_ids(motions, self.mesh_ids)
        self._tri = [TriMesh(np.asarray(m.triangles, float)) for m in scene.meshes]
        M = len(self._tri)
        self.kind = np.zeros(M, np.int64)
        self.par = np.zeros((M, 10))
        for k, (mid, tm) in enumerate(zip(self.mesh_ids, self._tri)):
            self.kind[k], self.par[k] = motions.get(mid, MeshMotion()).params(
                tm, key=f"mesh[{mid}].motion")
        self.offset = np.zeros((M, 3))
        self.mvel = np.zeros((M, 3))
        self.mforce = np.zeros((M, 3))
        # the displacement law each region variable holds now: offset _off0 at step _step0 moving
        # at _vel0 (fixed, velocity, servo), or the oscillation of par
        self._off0 = np.zeros((M, 3))
        self._vel0 = np.zeros((M, 3))
        self._step0 = np.zeros(M, np.int64)
        self._defined = [None] * M
        self.centroid0 = np.array([t.vertices.mean(axis=0) for t in self._tri]).reshape(M, 3)
        self.time = 0.0
        self.steps = 0
        self.n_builds = 1
        self.timings = {"build": 0.0, "run": 0.0, "heat": 0.0, "gather": 0.0, "setup": 0.0}
        self.heat = None
        if heat is not None:
            from granucond_fmu.thermal.conduction import HeatTransfer

            self.heat = HeatTransfer(scene, heat, mass=self.m)
        self._runtime = lammps_runtime
        self._lmp = None
        v0 = (np.zeros((n, 3)) if s.velocities is None
              else np.ascontiguousarray(s.velocities, float).reshape(n, 3))
        self._start(x, v0, np.zeros((n, 3)))

    # --- the LAMMPS instance --------------------------------------------------------------------
    def _start(self, x, v, w, restart: bytes | None = None):
        """A fresh LAMMPS instance holding spheres x, v, w (scene order) at self.steps, with its
        forces computed (run 0); restart: the bytes of a LAMMPS restart file of this setup
        (export_state), which also hold the contact histories."""
        t0 = time.perf_counter()
        self.close()
        self._lmp = self._runtime.Handle()
        d = tempfile.mkdtemp(prefix="granucond_lammps_")
        s = self.settings
        try:
            if restart is not None:
                path = os.path.join(d, "state.restart")
                with open(path, "wb") as f:
                    f.write(restart)
                # the regions as first defined (their offsets from the variables): the restart
                # holds each moving region's last displacement, from which LAMMPS takes the
                # wall velocity of the next step
                self._base = np.zeros_like(self.offset)
                self._lmp.commands(lammps_setup.setup_lines(
                    self.scene, data_file=path, dt=self.dt, skin=self.skin, gravity=self.g,
                    periodic=self.periodic, tsuji=s.tsuji, restart=True, base=self._base))
                return self._started(t0)
            path = os.path.join(d, "spheres.data")
            lo, hi = lammps_setup.box_bounds(self.scene, self.periodic, s.box_lo, s.box_hi,
                                             margin=4.0 * float(self.r.max()) + self.skin)
            lo = np.minimum(lo, x.min(axis=0) - 4.0 * float(self.r.max()))
            hi = np.maximum(hi, x.max(axis=0) + 4.0 * float(self.r.max()))
            if self.periodic.any():
                lo[self.periodic] = np.asarray(s.box_lo, float)[self.periodic]
                hi[self.periodic] = np.asarray(s.box_hi, float)[self.periodic]
            with open(path, "w") as f:
                f.write(lammps_setup.data_text(lo, hi, self._type, x, self.r, self.rho, v, w))
            self._base = self.offset.copy()
            self._lmp.commands(lammps_setup.setup_lines(
                self.scene, data_file=path, dt=self.dt, skin=self.skin, gravity=self.g,
                periodic=self.periodic, tsuji=s.tsuji, step=self.steps, base=self._base))
        finally:
            shutil.rmtree(d, ignore_errors=True)
        return self._started(t0)

    def _started(self, t0):
        self._defined = [None] * len(self._tri)
        self._define_motions()
        # the largest squared speed [m^2/s^2] reduced by LAMMPS on its ranks, for the blow-up
        # check of every step() without gathering the velocities to rank 0
        self._lmp.command("variable gc_v2 atom vx*vx+vy*vy+vz*vz")
        self._lmp.command("compute gc_v2max all reduce max v_gc_v2")
        self._lmp.command("run 0 post no")
        self._cache = {}
        self._mesh_after()
        self._xref = self.positions()
        self._mref = self.offset.copy()
        self.timings["setup"] += time.perf_counter() - t0

    def close(self) -> None:
        """End the LAMMPS instance (a new one starts with import_state)."""
        if getattr(self, "_lmp", None) is not None:
            self._lmp.close()
            self._lmp = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001, S110 - at interpreter shutdown LAMMPS may be gone
            pass

    def _define_motions(self):
        """(Re)define the region variables of every mesh whose displacement law changed."""
        lines = []
        for k in range(len(self._tri)):
            if self.kind[k] == OSCILLATION:
                p = self.par[k]
                law = ("osc", tuple(p))
                if self._defined[k] != law:
                    lines += lammps_setup.motion_lines(
                        k, None, None, 0.0, 0, self.dt,
                        oscillation=(p[0:3], p[3], p[4], p[5], p[6], p[7:10]), base=self._base[k])
            else:
                law = ("lin", tuple(self._off0[k]), tuple(self._vel0[k]), int(self._step0[k]))
                if self._defined[k] != law:
                    lines += lammps_setup.motion_lines(k, self._off0[k], self._vel0[k], 0.0,
                                                       int(self._step0[k]), self.dt,
                                                       base=self._base[k])
            self._defined[k] = law
        if lines:
            self._lmp.commands(lines)

    def _mesh_law(self):
        """Set each translating mesh's velocity for the next run from its motion (a servo: from
        the wall force of the last step), starting from where it is now."""
        for k in range(len(self._tri)):
            c = self.kind[k]
            if c == OSCILLATION:
                continue
            p = self.par[k]
            if c == FIXED:
                vel = np.zeros(3)
            elif c == VELOCITY:
                vel = p[0:3].copy()
            else:  # SERVO, walls.mesh_kinematics' law
                push = -float(self.mforce[k] @ p[0:3])
                u = min(1.0, max(-1.0, p[5] * (p[3] - push) / p[3]))
                vel = p[4] * u * p[0:3]
            if not np.array_equal(vel, self._vel0[k]) or self._defined[k] is None or \
                    self._defined[k][0] != "lin":
                self._off0[k] = self.offset[k]
                self._step0[k] = self.steps
                self._vel0[k] = vel
            self.mvel[k] = vel

    def _mesh_after(self):
        """Mesh offsets and velocities at self.steps (the laws the region variables hold), and
        the forces of the bed on the meshes of the last step [N]."""
        t = self.steps * self.dt
        for k in range(len(self._tri)):
            if self.kind[k] == OSCILLATION:
                p = self.par[k]
                w = 2.0 * math.pi * p[4]
                tau = t - p[6]
                self.offset[k] = p[7:10] + p[3] * (math.sin(w * tau + p[5]) - math.sin(p[5])) * p[0:3]
                self.mvel[k] = p[3] * w * math.cos(w * tau + p[5]) * p[0:3]
            else:
                self.offset[k] = self._off0[k] + self._vel0[k] * (self.steps - self._step0[k]) * self.dt
            # the wall fix's per-atom forces are those on the spheres: the bed's on the mesh is -
            self.mforce[k] = [-self._lmp.compute_global(f"gcf{k}", a) for a in range(3)]

    # --- stepping -------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance n steps of dt [s] (heat transfer, if on, every settings.interval steps)."""
        step_with_heat(self, n, self._advance)

    def _advance(self, n: int) -> None:
        servo = bool((self.kind == SERVO).any())
        left = int(n)
        while left > 0:
            m = min(left, SERVO_INTERVAL - self.steps % SERVO_INTERVAL) if servo else left
            self._mesh_law()
            self._define_motions()
            t0 = time.perf_counter()
            self._lmp.command(f"run {m} pre no post no")
            self.timings["run"] += time.perf_counter() - t0
            self.steps += m
            self.time = self.steps * self.dt
            left -= m
            self._cache = {}
            self._mesh_after()
        self._check_blowup()
        x = self._fetch("x")
        d = x - self._xref
        if self._cell is not None:  # a wrapped sphere has not moved a box side
            side = np.where(self.periodic, self._cell[1] - self._cell[0], np.inf)
            d = d - np.where(self.periodic, np.round(d / side) * side, 0.0)
        dm = self.offset - self._mref
        if max(float(np.einsum("ij,ij->i", d, d).max()),
               float(np.einsum("ij,ij->i", dm, dm).max(initial=0.0))) > (0.5 * self.skin) ** 2:
            # a sphere or a mesh moved by half the skin: the built-in DEM would have rebuilt its
            # neighbour list here, which makes the network due (ResolvePolicy.network_due)
            self.n_builds += 1
            self._xref = x
            self._mref = self.offset.copy()

    def _check_blowup(self):
        rmin = float(self.r.min())
        vmax = BLOWUP_STEP_FRACTION * rmin / self.dt
        v2max = self._lmp.compute_global("gc_v2max")
        if not (v2max <= vmax * vmax and np.isfinite(self._fetch("x")).all()):
            v = self._fetch("v")  # which sphere: gathered only now
            v2 = np.einsum("ij,ij->i", v, v)
            k = int(np.argmax(np.where(np.isfinite(v2), v2, np.inf)))
            what = (f"sphere {k} moves at {math.sqrt(v2[k]):.3g} m/s" if np.isfinite(v2[k])
                    else "a sphere's position or velocity is not finite")
            raise GranuCondError(
                f"the DEM (engine lammps) blew up at t = {self.time:.6g} s: {what}, with timestep "
                f"{self.dt:.4g} s = {self.dt / self.dt_limit:.3g} x its stable limit "
                f"{self.dt_limit:.4g} s: use timestep = \"auto\" or a step of at most "
                f"{self.dt_limit:.3g} s")

    # --- readable quantities (scene order) ------------------------------------------------------
    def _fetch(self, name):
        """The gathered (N, 3) array `name` of this chunk (cached; read only), gathered once."""
        a = self._cache.get(name)
        if a is None:
            t0 = time.perf_counter()
            a = self._lmp.gather(name, 3)
            a.flags.writeable = False
            self._cache[name] = a
            self.timings["gather"] += time.perf_counter() - t0
        return a

    @property
    def gathered(self) -> tuple:
        """Names of the per-sphere arrays ("x", "v", ...) gathered from LAMMPS since the last
        step: what this chunk has paid a gather for."""
        return tuple(k for k in self._cache if isinstance(k, str) and k != "pairs")

    def _gather(self, name):
        return self._fetch(name).copy()

    def positions(self) -> np.ndarray:
        """Centres (N, 3) [m] (in the periodic box on periodic axes)."""
        return self._gather("x")

    def velocities(self) -> np.ndarray:
        """Velocities (N, 3) [m/s]."""
        return self._gather("v")

    def angular_velocities(self) -> np.ndarray:
        """Angular velocities (N, 3) [rad/s]."""
        return self._gather("omega")

    def forces(self) -> np.ndarray:
        """Total force on each sphere (N, 3) [N] of the last step (contacts, walls, gravity)."""
        return self._gather("f")

    def _mesh_index(self, mesh) -> int:
        if isinstance(mesh, (int, np.integer)):
            return int(mesh)
        if mesh not in self.mesh_ids:
            raise SceneError(f"unknown mesh id {mesh!r}", key="mesh", value=mesh,
                             hint=closest(mesh, self.mesh_ids))
        return self.mesh_ids.index(mesh)

    def set_motion(self, mesh, motion) -> None:
        """Give mesh (id or index) a new MeshMotion from now on, starting where the mesh is."""
        k = self._mesh_index(mesh)
        self.kind[k], self.par[k] = motion.params(self._tri[k],
                                                  key=f"mesh[{self.mesh_ids[k]}].motion")
        self.par[k, 6] = self.time
        self.par[k, 7:10] = self.offset[k]
        self._off0[k] = self.offset[k]
        self._step0[k] = self.steps
        self._vel0[k] = 0.0
        self._defined[k] = None
        if self.kind[k] == FIXED:
            self.mvel[k] = 0.0

    def mesh_force(self, mesh) -> np.ndarray:
        """Force of the bed on the mesh (id or index) in the last step (3,) [N]."""
        return self.mforce[self._mesh_index(mesh)].copy()

    def mesh_displacement(self, mesh) -> np.ndarray:
        """Displacement of the mesh since the start (3,) [m]."""
        return self.offset[self._mesh_index(mesh)].copy()

    def mesh_position(self, mesh) -> np.ndarray:
        """Vertex centroid of the mesh now (3,) [m]."""
        k = self._mesh_index(mesh)
        return self.centroid0[k] + self.offset[k]

    def mesh_velocity(self, mesh) -> np.ndarray:
        """Velocity of the mesh (3,) [m/s]."""
        return self.mvel[self._mesh_index(mesh)].copy()

    def trimeshes(self) -> list:
        """The meshes as TriMesh objects at their current positions (scene mesh order)."""
        return [m.translated(self.offset[k]) for k, m in enumerate(self._tri)]

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy [J]."""
        v, w = self.velocities(), self.angular_velocities()
        return float(0.5 * (self.m @ (v ** 2).sum(axis=1)) + 0.5 * (self.I @ (w ** 2).sum(axis=1)))

    def potential_energy(self) -> float:
        """Gravitational potential -sum m g.x [J]."""
        return float(-(self.m @ (self.positions() @ self.g)))

    # --- contacts (GranuCond's own search of the gathered positions) ---------------------------
    def _pairs(self):
        c = self._cache.get("pairs")
        if c is None:
            # pair_contacts of the gathered positions, ordered as engine.DEM.contacts gives them
            # (by i, then j), from a Verlet list of candidates within the skin: per chunk only
            # their distance test (the full cell search of 1e5 spheres cost 0.4 s a chunk)
            c = self.verlet.contacts(self._fetch("x"))
            self._cache["pairs"] = c
        return c

    def _walls(self, k):
        key = ("walls", k)
        c = self._cache.get(key)
        if c is None:
            off = self.offset[k]
            c = wall_contacts(self.positions() - off, self.r, [self._tri[k]])
            c.point += off
            self._cache[key] = c
        return c

    def contact_counts(self) -> tuple[int, int]:
        """(touching sphere pairs, touching sphere-mesh contacts) now."""
        return len(self._pairs().i), sum(len(self._walls(k).particle)
                                         for k in range(len(self._tri)))

    def contact_signature(self, meshes=None) -> tuple[int, int, int]:
        """(touching pairs, touching sphere-mesh contacts of `meshes` (default: all), a 63-bit
        hash of the set of both) now, as plain ints: equal signatures, the same contacts."""
        ks = (range(len(self._tri)) if meshes is None else
              [self._mesh_index(m) for m in meshes])
        p = self._pairs()
        h = hashlib.blake2b(digest_size=8)
        h.update(np.ascontiguousarray(p.i, np.int64).tobytes())
        h.update(np.ascontiguousarray(p.j, np.int64).tobytes())
        nw = 0
        for k in ks:
            w = self._walls(k)
            nw += len(w.particle)
            h.update(np.int64(k).tobytes())
            h.update(np.ascontiguousarray(w.particle, np.int64).tobytes())
        return len(p.i), nw, int.from_bytes(h.digest(), "little") & ((1 << 63) - 1)

    def contacts(self, mesh_order="electrodes"):
        """The current contacts in the electrics' form (PairContacts, WallContacts), scene indices,
        as engine.DEM.contacts: mesh_order "electrodes" (scene.conductivity.meshes), "scene", or
        a list of mesh ids."""
        ids = self.mesh_ids
        order = self._mesh_order(mesh_order, ids)
        p = self._pairs()
        pairs = type(p)(p.i.copy(), p.j.copy(), p.d.copy(),
                        None if p.shift is None else p.shift.copy())
        parts = []
        for c, mid in enumerate(order):
            w = self._walls(ids.index(mid))
            parts.append(WallContacts(w.particle.copy(), np.full(len(w.particle), c, np.int64),
                                      w.point.copy(), w.h.copy()))
        if not parts:
            return pairs, WallContacts.empty()
        return pairs, WallContacts(*(np.concatenate([getattr(q, f) for q in parts])
                                     for f in ("particle", "mesh", "point", "h")))

    def memory_bytes(self) -> int:
        """Bytes of GranuCond's arrays of this engine (LAMMPS's own memory not counted)."""
        return int(sum(a.nbytes for a in self.__dict__.values() if isinstance(a, np.ndarray))
                   + self.verlet.memory_bytes())

    # --- saved state (restart files, FMU states) ------------------------------------------------
    # GranuCond's arrays (positions, velocities, angular velocities, mesh offsets, velocities,
    # forces and motions, the servo's displacement law, steps, time) and LAMMPS's own restart file
    # (write_restart: its binary data, which holds the contact histories of the pair style and
    # the wall fixes) as one uint8 array: a continued run goes on with the tangential and rolling
    # histories (measured: the positions of the continued run within 1e-12 m of the
    # uninterrupted one, not bit for bit: LAMMPS rebuilds its neighbour lists in another order).
    # The restored spheres are checked against the saved positions.
    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays {name: ndarray}) of the state now, for `import_state`."""
        arrays = {"x": self.positions(), "v": self.velocities(), "w": self.angular_velocities(),
                  "xref": self._xref, "mesh_ref": self._mref, "mesh_offset": self.offset, "mesh_velocity": self.mvel,
                  "mesh_force": self.mforce, "mesh_par": self.par, "mesh_off0": self._off0,
                  "mesh_vel0": self._vel0, "mesh_step0": self._step0, "mesh_kind": self.kind}
        d = tempfile.mkdtemp(prefix="granucond_lammps_")
        try:
            path = os.path.join(d, "state.restart")
            self._lmp.command(f"write_restart {path}")
            with open(path, "rb") as f:
                arrays["lammps_restart"] = np.frombuffer(f.read(), np.uint8).copy()
        finally:
            shutil.rmtree(d, ignore_errors=True)
        plain = {"engine": STATE_ENGINE, "time": float(self.time), "steps": int(self.steps),
                 "n_builds": int(self.n_builds), "dt": float(self.dt), "n": int(self.n),
                 "timings": dict(self.timings)}
        return plain, arrays

    def import_state(self, plain: dict, reader) -> None:
        """Restore a state of `export_state` (checked by the state_file.Reader) into this engine,
        built from the same scene: a new LAMMPS instance continues from it."""
        value = reader.value
        if plain.get("engine") != STATE_ENGINE:
            reader.fail(f"the DEM state is of engine {plain.get('engine', 'granucond')!r}, the "
                        "scene runs engine 'lammps'")
        n = self.n
        self._check_saved(plain, reader)
        per = {k: reader.array(k, "f", shape=(n, 3), dtype=np.float64) for k in ("x", "v", "w",
                                                                                  "xref")}
        M = len(self._tri)
        mesh = {k: reader.array(k, "f", shape=self.par.shape if k == "mesh_par" else (M, 3),
                                dtype=np.float64)
                for k in ("mesh_ref", "mesh_offset", "mesh_velocity", "mesh_force", "mesh_par",
                          "mesh_off0", "mesh_vel0")}
        step0 = reader.array("mesh_step0", "iu", shape=(M,), dtype=np.int64)
        kind = reader.index("mesh_kind", 4, length=M)
        for k, a in per.items():
            reader.finite(k, a)
        for k, a in mesh.items():
            # (a motion's parameters may be unbounded: a servo's max_velocity = inf, no limit)
            reader.entries(k, a, ~np.isnan(a) if k == "mesh_par" else np.isfinite(a),
                           "not a finite number")
        steps = value(plain, "steps", int, "dem")  # (checked >= 0 by _check_saved)
        reader.entries("mesh_step0", step0, (step0 >= 0) & (step0 <= steps),
                       f"not a step in [0, {steps}] (a motion starts at a step taken)")
        self.steps = value(plain, "steps", int, "dem")
        self.time = value(plain, "time", float, "dem")
        self.n_builds = value(plain, "n_builds", int, "dem")
        self.timings = {str(a): float(b) for a, b in value(plain, "timings", dict,
                                                           "dem").items()}
        self.offset[:] = mesh["mesh_offset"]
        self.mvel[:] = mesh["mesh_velocity"]
        self.par[:] = mesh["mesh_par"]
        self._off0[:] = mesh["mesh_off0"]
        self._vel0[:] = mesh["mesh_vel0"]
        self._step0[:] = step0
        self.kind[:] = kind
        blob = reader.array("lammps_restart", "u", ndim=1, dtype=np.uint8)
        force = mesh["mesh_force"].copy()
        try:
            self._start(per["x"], per["v"], per["w"], restart=blob.tobytes())
        except GranuCondError as e:
            reader.fail(f"LAMMPS does not read its restart data back ({e})")
        x = self.positions()
        if self._lmp.natoms() != n or not np.array_equal(x, per["x"]):
            reader.fail("the LAMMPS restart data do not hold the saved spheres")
        # the servo goes on from the force it last saw (the same up to rounding)
        self.mforce[:] = force
        self._xref = per["xref"].copy()
        self._mref = mesh["mesh_ref"].copy()
