"""`DEM`: spheres and moving meshes under Hertz-Mindlin-Tsuji contacts and gravity.

Built from a `Scene` (materials, interactions, particles, meshes) plus plain settings objects:

    dem = DEM(scene, DEMSettings(gravity=(0, 0, -9.81)), motions={"lid": MeshMotion("servo", ...)},
              heat=HeatSettings(initial_temperature=300.0))
    dem.step(1000)
    dem.mesh_force("lid"), dem.mesh_position("lid"), dem.positions(), dem.contacts()

Per step (velocity Verlet, integrate.py): half kick + drift, mesh motion, then the forces of the
Verlet-list pairs (contact_model.pair_chunk, parallel over chunks of pairs with per-chunk buffers)
and of the wall candidates (walls.wall_forces, in chunk 0) in one parallel region (`_forces`),
gravity, second half kick with the buffers' reduction. Steps run inside one numba
loop until a sphere has moved more than skin/2 (or a mesh more than skin/2) since the last build; the
list is then rebuilt: periodic wrap, spatial sort of the spheres (cache locality), cell binning of
neighbors.py, contact history carried by particle tags.

Particles are stored in the sorted order internally; everything readable is in the scene's order.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from granucond_fmu.dem.contact_model import build_tables, pair_chunk
from granucond_fmu.dem.engine_common import (BLOWUP_STEP_FRACTION, EPS, EngineCommon,
                                             check_motion_ids, periodic_box, sphere_materials,
                                             verlet_skin)
from granucond_fmu.dem.heat_stepping import step_with_heat
from granucond_fmu.dem.integrate import (finish_and_start, finish_and_start_serial, kick_drift,
                                         kick_drift_serial, reduce_kick, reduce_kick_serial)
from granucond_fmu.dem.neighbor_list import build_pairs, carry_history, pair_keys, spatial_order
from granucond_fmu.dem.state import PairList, Spheres, WallList
from granucond_fmu.dem.timestep import choose_dt, step_limits
from granucond_fmu.dem.walls import (ROTATION, MeshMotion, MeshSet, body_points, mesh_far,
                                     mesh_kinematics, wall_forces, world_points)
from granucond_fmu.errors import GranuCondError, SceneError, closest
from granucond_fmu.geometry.builds import PARALLEL_MIN, two_builds
from granucond_fmu.geometry.contacts import PairContacts, WallContacts, wall_contacts
from granucond_fmu.geometry.mesh_contacts import TriMesh
from granucond_fmu.scene.model import LENGTH_MAX
from granucond_fmu.scene.schema import MAGNITUDE_MAX, SIMULATION
from granucond_fmu.scene.settings import scene_key, table_values

# BLOWUP_STEP_FRACTION (engine_common.py): the step's displacement, in smallest radii, that is a
# blow-up (`DEM._check_blowup`)

# the state arrays of rigid bodies in a saved state (rigid_bodies.RigidBodies; that module is
# imported only by a DEM with bodies)
BODY_STATE = ("X", "V", "q", "pq", "F", "T", "W")

# PARALLEL_MIN (geometry/builds.py): below this many spheres the thread launches of the parallel
# kernels cost more than they save, and the serial build of the step loop is used (see _run)


@dataclass
class DEMSettings:
    """DEM settings, SI units. The fields that are [simulation] keys carry its names and defaults
    (scene.schema.SIMULATION, the one place they are written; `from_table` builds them from the
    checked table):

    timestep [s] (None: timestep_fraction * the smallest Rayleigh time; a larger user step than
    the stable limit is warned about, see timestep.py); gravity (3,) [m/s^2]; skin [m] of the
    Verlet list (None: 0.1 of the mean diameter); periodic (3,) bool with box_lo, box_hi (3,) [m]
    for the periodic axes; tsuji: "exact" (collision restitution = coefficientRestitution) or
    "polynomial" (LAMMPS's fit). Not scene keys: characteristic_velocity [m/s] for the Hertz-time
    check; sort: spatially sort at rebuilds; velocities (N, 3) [m/s] initial (default 0)."""

    timestep: float | None = scene_key(SIMULATION, "timestep")
    timestep_fraction: float = scene_key(SIMULATION, "timestep_fraction")
    gravity: tuple = scene_key(SIMULATION, "gravity", convert=tuple)
    skin: float | None = scene_key(SIMULATION, "skin")
    periodic: tuple = scene_key(SIMULATION, "periodic", convert=tuple)
    box_lo: tuple | None = scene_key(SIMULATION, "box_lo", convert=tuple)
    box_hi: tuple | None = scene_key(SIMULATION, "box_hi", convert=tuple)
    tsuji: str = scene_key(SIMULATION, "tsuji")
    characteristic_velocity: float = 1.0
    sort: bool = True
    velocities: np.ndarray | None = None

    @classmethod
    def from_table(cls, simulation: dict, **plain) -> "DEMSettings":
        """The settings of a checked [simulation] table (Scene.simulation); `plain`: the fields
        that are not scene keys."""
        return cls(**table_values(cls, simulation), **plain)


@nb.njit(cache=True)
def _mix64(z):
    """splitmix64's finaliser: a well-spread 64-bit image of the uint64 z."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def _contact_hash(x, r, pi, pj, pimg, shifts, tag, cp, ct, now, ntri, counted):
    """(touching pairs, touching sphere-triangle candidates, hash) of the contact set now: the
    pairs of the list (pi, pj, image pimg of shifts) with centre distance < r_i + r_j and the wall
    candidates (cp, ct) with now = 1 on a triangle with counted[ct] true, each keyed by particle
    tags (tag_lo n + tag_hi; tag ntri + triangle), so the hash does not depend on the internal
    order. The hash is the wrapping sum
    of splitmix64 images of the keys (pair and wall keys in separate domains): a set hash, one
    pass, no sort."""
    n = np.uint64(max(tag.shape[0], 1))
    h = np.uint64(0)
    npairs = 0
    for e in range(pi.shape[0]):
        i = pi[e]
        j = pj[e]
        dx = x[j, 0] + shifts[pimg[e], 0] - x[i, 0]
        dy = x[j, 1] + shifts[pimg[e], 1] - x[i, 1]
        dz = x[j, 2] + shifts[pimg[e], 2] - x[i, 2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) < r[i] + r[j]:
            npairs += 1
            a = tag[i]
            b = tag[j]
            if a > b:
                a, b = b, a
            key = np.uint64(a) * n + np.uint64(b)
            h += _mix64(key * np.uint64(2))
    nwalls = 0
    nt = np.uint64(max(ntri, 1))
    for e in range(cp.shape[0]):
        if now[e] != 0 and counted[ct[e]]:
            nwalls += 1
            key = np.uint64(tag[cp[e]]) * nt + np.uint64(ct[e])
            h += _mix64(key * np.uint64(2) + np.uint64(1))
    return npairs, nwalls, h


# A wall candidate costs about this many list pairs in the force loop (wall_forces: 72 us for the
# 485 candidates of the 10k bench bed, pair chunks 0.9 ms for its 37154 pairs, one thread)
WALL_PAIR_COST = 6


def _forces(s, p, wc, ms, law, dt):
    """The pair forces (contact_model.pair_chunk) and the wall forces (walls.wall_forces) of one
    step into the chunk buffers s.fbuf, s.tbuf in one parallel region: chunk 0 also does the
    walls (after its pairs, into its buffer 0) and so takes WALL_PAIR_COST pairs fewer per wall
    candidate; the walls were a serial stretch after the parallel pair loop."""
    nc = s.fbuf.shape[0]
    extra = WALL_PAIR_COST * wc.cp.shape[0] if nc > 1 else 0
    for c in nb.prange(nc):
        pair_chunk(s, p, law, dt, c, extra)
        if c == 0:
            wall_forces(s, wc, ms, law, dt)


_forces, _forces_serial = two_builds(_forces)


def _run(nsteps, pending, t0, dt, half_skin, s, p, law, wc, ms):
    """Up to nsteps steps of dt [s] from step t0 (the step count so far, a float: the time is
    t0 dt [s], the same product however the steps were chunked: a restart or an FMU's small steps
    move the meshes bit for bit as one run) on the spheres s (state.Spheres), pairs p
    (PairList), wall candidates wc (WallList) and meshes ms (MeshArrays) under law (ContactLaw);
    half_skin [m] the list's displacement limit. Returns (steps completed, True if it stopped for a
    rebuild: the drift of the next step is then done and its forces pending)."""
    if nsteps <= 0:
        return 0, pending
    if not pending:
        far = kick_drift(s, dt, half_skin) > 0
        mesh_kinematics(ms, t0 * dt, dt)
        if far or mesh_far(ms, half_skin):
            return 0, True
    k = 0
    while True:
        _forces(s, p, wc, ms, law, dt)
        k += 1
        if k == nsteps:
            reduce_kick(s, dt)
            return k, False
        far = finish_and_start(s, dt, half_skin) > 0
        mesh_kinematics(ms, (t0 + k) * dt, dt)
        if far or mesh_far(ms, half_skin):
            return k, True


# One loop source, two builds (builds.py): _run calls the parallel kernels, _run_serial the serial
# ones (small systems, below PARALLEL_MIN spheres, where thread launches dominate). Not one build
# with an `if par` branch: a jitted loop that merely contains calls of parallel kernels runs its
# serial path as slowly. Large systems take the parallel build even on one thread: there the serial
# kernels, inlined into one big loop, ran at 8.3 M particle-steps per CPU second against 9.2 M for
# the parallel build on one thread (settled 1e4 bed of bench dem; 3.0 M against 5.2 M before the
# kernels were inlined).
_run, _run_serial = two_builds(_run, parallel=False, serial_callees={
    "_forces": _forces_serial, "kick_drift": kick_drift_serial,
    "reduce_kick": reduce_kick_serial, "finish_and_start": finish_and_start_serial})


class DEM(EngineCommon):
    """A DEM of the scene's spheres and meshes (see the module docstring)."""

    def __init__(self, scene, settings: DEMSettings | None = None,
                 motions: dict | None = None, heat=None):
        s = settings or DEMSettings()
        self.settings = s
        self.scene = scene
        p = scene.particles
        x = np.ascontiguousarray(p.x, float).reshape(-1, 3)
        n = len(x)
        r = np.ascontiguousarray(p.radius, float).reshape(n)
        pmat_names, mat, rho, E, nu = sphere_materials(scene)
        midx = scene.material_index()
        used = set(pmat_names) | {mm.material for mm in scene.meshes}
        self.tables = build_tables(scene, used, s.tsuji)
        self._law = self.tables.law()
        mass = rho[mat] * 4.0 / 3.0 * np.pi * r ** 3
        self.n = n
        self.t_rayleigh, self.dt_limit = (step_limits(r, rho[mat], E[mat], nu[mat],
                                                      s.characteristic_velocity) if n else
                                          (np.inf, np.inf))
        self.dt = choose_dt(s.timestep, s.timestep_fraction, r, rho[mat], E[mat], nu[mat],
                            s.characteristic_velocity) if n else (s.timestep or 1e-6)
        self.skin = verlet_skin(s.skin, r)
        self.g = np.asarray(s.gravity, float).reshape(3)
        self.periodic, self.box_lo, self.box_hi = periodic_box(s)
        if self.periodic.any():
            span = (self.box_hi - self.box_lo)[self.periodic]
            if (span < 2 * (2 * r.max() + self.skin)).any():
                raise SceneError("a periodic box side must be at least twice the interaction "
                                 "range 2 (2 r_max + skin)", key="box_hi", value=s.box_hi)
        # --- per-particle state (internal order) ---
        self.tag = np.arange(n, dtype=np.int64)
        self.x = x.copy()
        self.v = (np.zeros((n, 3)) if s.velocities is None
                  else np.ascontiguousarray(s.velocities, float).reshape(n, 3).copy())
        self.w = np.zeros((n, 3))
        self.f = np.zeros((n, 3))
        self.tq = np.zeros((n, 3))
        self.r = r.copy()
        self.m = mass
        self.minv = 1.0 / mass
        inertia = 0.4 * mass * r * r
        self.I = inertia
        self.iinv = 1.0 / inertia
        self.mat = mat
        # --- rigid multisphere bodies (rigid_bodies.py): spheres sharing a body id ---
        self.rb = None
        if p.body is not None and len(np.unique(p.body)) != n:
            self._make_bodies(np.asarray(p.body), rho[mat])
        # --- meshes ---
        motions = dict(motions or {})
        ids = [mm.id for mm in scene.meshes]
        check_motion_ids(motions, ids)
        trimeshes = [TriMesh(np.asarray(mm.triangles, float)) for mm in scene.meshes]
        self.meshes = MeshSet(trimeshes, [midx[mm.material] for mm in scene.meshes],
                              [motions.get(mid, MeshMotion()) for mid in ids], ids)
        self.time = 0.0
        self.steps = 0
        self.n_builds = 0
        self.timings = {"build": 0.0, "run": 0.0, "heat": 0.0}
        nc = nb.get_num_threads() if self.n >= PARALLEL_MIN else 1
        self._nc = nc
        self.fbuf = np.zeros((nc, n, 3))
        self.tbuf = np.zeros((nc, n, 3))
        self.pi = self.pj = self.pimg = np.empty(0, np.int32)
        self.h = self.hr = np.zeros((0, 3))
        self.shifts = np.zeros((27, 3))
        self.cp = self.ct = np.empty(0, np.int32)
        self.wh = self.whr = np.zeros((0, 3))
        self.was = np.zeros(0, np.int8)
        self._pending = False
        self.rebuild_lists()
        # --- heat ---
        self.heat = None
        if heat is not None:
            from granucond_fmu.thermal.conduction import HeatTransfer

            self.heat = HeatTransfer(scene, heat, mass=self.m[np.argsort(self.tag)])
        # forces of the start configuration, so the first half kick uses them
        self._forces_only()

    # --- rigid bodies ---------------------------------------------------------------------------
    # per-sphere body arrays, permuted with the spheres at each spatial sort: body index, offset in
    # the body's principal frame [m], body mass [kg] (what the contact kernels see)
    _BODY_SPHERE = ("sb", "dref", "mc")

    def _make_bodies(self, body, rho):
        """The rigid bodies of the spheres (scene order, before the first sort): mass properties,
        principal frames, sphere masses as shares of their body's (rigid_bodies.RigidBodies)."""
        from granucond_fmu.dem.rigid_bodies import RigidBodies

        if self.periodic.any():
            raise SceneError("rigid multisphere bodies (the body column, [[template]]) move in a "
                             "box without periodic axes", key="periodic",
                             value=self.periodic.tolist())
        rb = RigidBodies(self.x, self.r, rho, body, self.v)
        self.rb = rb
        self.sb, self.dref, self.mc = rb.sb, rb.dref, rb.contact_mass
        self.m = rb.sphere_mass
        self.minv = 1.0 / self.m

    def set_body_velocities(self, V, W) -> None:
        """Give the bodies (np.unique(body) order) centre velocities V (B, 3) [m/s] and angular
        velocities W (B, 3) [rad/s] (space frame); the member spheres follow at once."""
        from granucond_fmu.dem.rigid_bodies import body_kick

        if self.rb is None:
            raise SceneError("set_body_velocities needs rigid bodies (a body column)", key="body",
                             value=None)
        V = np.asarray(V, float).reshape(-1, 3)
        W = np.asarray(W, float).reshape(-1, 3)
        for k in range(self.rb.n_bodies):
            self.rb.set_velocity(k, V[k], W[k])
        body_kick(self._body_arguments()[0], self.kernel_arguments()[2], 0.0)

    def body_positions(self) -> np.ndarray:
        """Centres of mass (B, 3) [m] of the rigid bodies (np.unique(body) order)."""
        return self.rb.body_positions()

    # --- neighbour list -------------------------------------------------------------------------
    def rebuild_lists(self):
        """Build the pair and wall candidate lists anew (periodic centres wrapped, spheres
        spatially sorted if settings.sort), carrying the contact histories over by sphere
        tag; what the step loop does when a sphere or a mesh moved half the skin."""
        t0 = time.perf_counter()
        n = self.n
        if self.periodic.any():
            L = self.box_hi - self.box_lo
            ax = self.periodic
            self.x[:, ax] = self.box_lo[ax] + np.mod(self.x[:, ax] - self.box_lo[ax], L[ax])
        # keys of the old list, before the permutation
        ok, oh, ohr = self._old_pair_history()
        wk, wh_, wwas = self._old_wall_history()
        if self.settings.sort and n > 1:
            perm = spatial_order(self.x, 2.0 * float(self.r.max()) + self.skin)
            for name in ("x", "v", "w", "f", "tq", "r", "m", "minv", "I", "iinv", "mat", "tag") + (
                    self._BODY_SPHERE if self.rb is not None else ()):
                setattr(self, name, np.ascontiguousarray(getattr(self, name)[perm]))
        if n > 1:
            self.pi, self.pj, self.pimg, self.shifts = build_pairs(
                self.x, self.r, self.skin, self.box_lo, self.box_hi, self.periodic)
            if self.rb is not None:  # spheres of one rigid body do not interact
                keep = self.sb[self.pi] != self.sb[self.pj]
                self.pi, self.pj, self.pimg = self.pi[keep], self.pj[keep], self.pimg[keep]
        keys, sign = pair_keys(self.tag, self.pi, self.pj, max(n, 1))
        self.h = carry_history(ok, oh, keys, sign)
        self.hr = carry_history(ok, ohr, keys, sign) if self.tables.rolling else np.zeros((0, 3))
        self.cp, self.ct = self.meshes.candidates(self.x, self.r, self.skin)
        ntri = max(len(self.meshes.tri), 1)
        nk = self.tag[self.cp].astype(np.int64) * ntri + self.ct
        ones = np.ones(len(nk))
        self.wh = carry_history(wk, wh_, nk, ones)
        self.whr = carry_history(wk, np.zeros((len(wk), 3)) if wwas is None else wwas[1], nk, ones)
        self.was = carry_history(wk, (wwas[0] if wwas is not None else np.zeros((0, 1))), nk,
                                 ones)[:, 0].astype(np.int8) if len(wk) else np.zeros(len(nk),
                                                                                       np.int8)
        self.now = np.zeros(len(nk), np.int8)
        self.dist = np.zeros(len(nk))
        self.cq = np.zeros((len(nk), 3))
        self.xref = self.x.copy()
        self.meshes.offset_ref[:] = self.meshes.offset
        self.meshes.rot_ref[:] = self.meshes.rot
        self.n_builds += 1
        self.timings["build"] += time.perf_counter() - t0

    def _old_pair_history(self):
        if len(self.pi) == 0:
            return np.empty(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        keys, sign = pair_keys(self.tag, self.pi, self.pj, max(self.n, 1))
        o = np.argsort(keys)
        hr = self.hr[o] * sign[o, None] if self.tables.rolling else np.zeros((len(o), 3))
        return keys[o], self.h[o] * sign[o, None], hr

    def _old_wall_history(self):
        if len(self.cp) == 0:
            return np.empty(0, np.int64), np.zeros((0, 3)), None
        ntri = max(len(self.meshes.tri), 1)
        keys = self.tag[self.cp].astype(np.int64) * ntri + self.ct
        o = np.argsort(keys)
        return keys[o], self.wh[o], (self.was[o].astype(float)[:, None], self.whr[o])

    # --- stepping -------------------------------------------------------------------------------
    def kernel_arguments(self):
        """(dt [s], half skin [m], Spheres, PairList, ContactLaw, WallList, MeshArrays): what the step
        loop and its kernels take (state.py), views of the DEM's arrays (also for profiling the
        kernels one by one, bench.dem)."""
        t = self.tables
        # with bodies, the contact kernels see the body mass on a member sphere (rigid_bodies.py)
        spheres = Spheres(self.x, self.v, self.w, self.f, self.tq, self.r,
                          self.m if self.rb is None else self.mc, self.minv,
                          self.iinv, self.mat, self.xref, self.g, self.fbuf, self.tbuf)
        pairs = PairList(self.pi, self.pj, self.pimg, self.shifts, self.h,
                         self.hr if t.rolling else np.zeros((len(self.pi), 3)))
        walls = WallList(self.cp, self.ct, self.wh,
                         self.whr if t.rolling else np.zeros((len(self.cp), 3)), self.was,
                         self.now, self.dist, self.cq)
        return (self.dt, 0.5 * self.skin, spheres, pairs, self._law, walls, self.meshes.arrays())

    @property
    def parallel(self) -> bool:
        """Does the DEM step with the parallel builds of its kernels (n >= PARALLEL_MIN spheres)?"""
        return self.n >= PARALLEL_MIN

    def memory_bytes(self) -> int:
        """Bytes held in the DEM's arrays (state, lists, histories, buffers, meshes)."""
        tot = sum(a.nbytes for a in self.__dict__.values() if isinstance(a, np.ndarray))
        tot += sum(a.nbytes for a in self.meshes.__dict__.values() if isinstance(a, np.ndarray))
        return int(tot)

    def _check_threads(self):
        nc = nb.get_num_threads() if self.parallel else 1
        if nc != self._nc:
            self._nc = nc
            self.fbuf = np.zeros((nc, self.n, 3))
            self.tbuf = np.zeros((nc, self.n, 3))

    def _forces_only(self):
        """Forces of the current configuration into f, tq, without moving (dt = 0 kick)."""
        a = list(self.kernel_arguments())
        a[0] = 0.0
        # pending=True: skip the drift, compute forces; a zero step leaves v and history alone
        # (the history increment v_t dt is 0)
        self._loop()(1, True, float(self.steps), *a, *self._body_arguments())

    def _loop(self):
        """The step loop: engine._run of single spheres, or rigid_bodies.run_bodies with bodies
        (each in its parallel or serial build)."""
        if self.rb is None:
            return _run if self.parallel else _run_serial
        from granucond_fmu.dem import rigid_bodies

        return rigid_bodies.run_bodies if self.parallel else rigid_bodies.run_bodies_serial

    def _body_arguments(self) -> tuple:
        """() without bodies, else (rigid_bodies.Bodies,): the body loop's last argument."""
        return () if self.rb is None else (self.rb.arrays(self.sb, self.dref),)

    def step(self, n: int = 1) -> None:
        """Advance n steps of dt [s] (heat transfer, if on, every settings.interval steps:
        heat_stepping.step_with_heat, shared with the LAMMPS engine)."""
        step_with_heat(self, n, self._advance)

    def _advance(self, n):
        self._check_threads()
        left = n
        while left > 0:
            t0 = time.perf_counter()
            run = self._loop()
            done, stop = run(left, self._pending, float(self.steps), *self.kernel_arguments(),
                             *self._body_arguments())
            self.timings["run"] += time.perf_counter() - t0
            self.steps += done
            # the DEM's clock is its step count: time = steps dt on one grid, however the steps
            # were chunked (a continued run and an FMU's small communication steps agree)
            self.time = self.steps * self.dt
            left -= done
            self._pending = stop
            # before a rebuild: NaN or far-flung centres would wreck its cell binning
            self._check_blowup()
            if stop:
                self.rebuild_lists()

    def _check_blowup(self):
        """GranuCondError when a centre or velocity is not finite, or when a sphere or a mesh
        moves more than BLOWUP_STEP_FRACTION of the smallest radius in one step (|v| dt) now.
        O(N) numpy over the velocities, once per run of the step loop."""
        if self.n == 0:
            return
        rmin = float(self.r.min())
        vmax = BLOWUP_STEP_FRACTION * rmin / self.dt
        v2 = np.einsum("ij,ij->i", self.v, self.v)
        k = int(np.argmax(v2))
        # `not <=`: a NaN fails it as well
        if not (v2[k] <= vmax * vmax and np.isfinite(self.x).all()):
            if not (np.isfinite(self.x).all() and np.isfinite(v2).all()):
                what = "a sphere's position or velocity is not finite (NaN or inf)"
            else:
                speed = math.sqrt(v2[k])
                what = (f"sphere {int(self.tag[k])} moves at {speed:.3g} m/s, "
                        f"{speed * self.dt / rmin:.3g} smallest radii per step (limit "
                        f"{BLOWUP_STEP_FRACTION:g})")
            raise GranuCondError(
                f"the DEM blew up at t = {self.time:.6g} s: {what}, with timestep "
                f"{self.dt:.4g} s = {self.dt / self.dt_limit:.3g} x its stable limit "
                f"(dt_limit) {self.dt_limit:.4g} s: use timestep = \"auto\" or a step of at "
                f"most {self.dt_limit:.3g} s")
        ms = self.meshes
        if len(ms):
            mv2 = np.einsum("ij,ij->i", ms.velocity, ms.velocity)
            if ms.turned.any():
                # a turning mesh: the speed of its farthest vertex, |v_c| + |omega| (|g - c| + rmax)
                arm = np.linalg.norm(ms.centroid0 + ms.offset - ms.pivot, axis=1) + ms.rmax
                mv2 = (np.sqrt(mv2) + np.linalg.norm(ms.omega, axis=1) * arm) ** 2
            m = int(np.argmax(mv2))
            if not (mv2[m] <= vmax * vmax and np.isfinite(ms.offset).all()):
                speed = math.sqrt(mv2[m]) if np.isfinite(mv2[m]) else mv2[m]
                raise GranuCondError(
                    f"the DEM blew up at t = {self.time:.6g} s: mesh {ms.ids[m]!r} moves at "
                    f"{speed:.3g} m/s, {speed * self.dt / rmin:.3g} smallest radii per step of "
                    f"{self.dt:.4g} s (limit {BLOWUP_STEP_FRACTION:g}; stable step dt_limit "
                    f"{self.dt_limit:.4g} s): lower its motion's velocity, max_velocity or "
                    "amplitude x frequency, angular_velocity (or the timestep)")

    # --- readable quantities (scene order) ------------------------------------------------------
    def _scene_order(self, a):
        out = np.empty_like(a)
        out[self.tag] = a
        return out

    def positions(self) -> np.ndarray:
        """Centres (N, 3) [m]."""
        return self._scene_order(self.x)

    def velocities(self) -> np.ndarray:
        """Velocities (N, 3) [m/s]."""
        return self._scene_order(self.v)

    def angular_velocities(self) -> np.ndarray:
        """Angular velocities (N, 3) [rad/s]."""
        return self._scene_order(self.w)

    def forces(self) -> np.ndarray:
        """Total force on each sphere (N, 3) [N] of the last step (contacts + gravity)."""
        return self._scene_order(self.f)

    def _mesh_index(self, mesh) -> int:
        if isinstance(mesh, (int, np.integer)):
            return int(mesh)
        ids = self.meshes.ids
        if mesh not in ids:
            raise SceneError(f"unknown mesh id {mesh!r}", key="mesh", value=mesh,
                             hint=closest(mesh, ids))
        return ids.index(mesh)

    def set_motion(self, mesh, motion) -> None:
        """Give mesh (id or index) a new MeshMotion from now on (a timed change), starting from
        where the mesh is: its offset is continuous (walls.py: an oscillation runs from the
        offset and the time it has now)."""
        k = self._mesh_index(mesh)
        ms = self.meshes
        ms.kind[k], ms.par[k] = motion.params(ms.meshes[k], key=f"mesh[{ms.ids[k]}].motion")
        ms.par[k, 6] = self.time
        if ms.kind[k] == ROTATION:
            # turns from its pose now (rotation, centroid) about the centre it was given
            ms.pose0[k, :, :3] = ms.rot[k]
            ms.pose0[k, :, 3] = ms.centroid0[k] + ms.offset[k]
            ms.pivot[k] = ms.par[k, 7:10]
            ms.turned[k] = 1
        else:
            ms.par[k, 7:10] = ms.offset[k]

    def mesh_force(self, mesh) -> np.ndarray:
        """Force of the bed on the mesh (id or index) in the last step (3,) [N]."""
        return self.meshes.force[self._mesh_index(mesh)].copy()

    def mesh_displacement(self, mesh) -> np.ndarray:
        """Displacement of the mesh's vertex centroid since the start (3,) [m] (of every vertex for
        a mesh that only translates)."""
        return self.meshes.offset[self._mesh_index(mesh)].copy()

    def mesh_rotation(self, mesh) -> np.ndarray:
        """Rotation (3, 3) of the mesh since the start about its start centroid: a vertex v0 of the
        scene is at R (v0 - c0) + c0 + mesh_displacement now (identity for a translating mesh)."""
        return self.meshes.rot[self._mesh_index(mesh)].copy()

    def mesh_angular_velocity(self, mesh) -> np.ndarray:
        """Angular velocity of the mesh (3,) [rad/s] (0 unless it rotates)."""
        return self.meshes.omega[self._mesh_index(mesh)].copy()

    def mesh_center(self, mesh) -> np.ndarray:
        """Centre of the mesh's rotation now (3,) [m] (a rotating mesh, or one that has rotated;
        its start centroid for any other)."""
        return self.meshes.pivot[self._mesh_index(mesh)].copy()

    def mesh_torque(self, mesh) -> np.ndarray:
        """Torque of the bed on a rotating mesh about mesh_center in the last step (3,) [N m] (the
        torque a drum's drive must supply is its negative). SceneError for a mesh that never
        rotated (its torque is not accumulated: the translating path stays as cheap as before)."""
        k = self._mesh_index(mesh)
        if not self.meshes.turned[k]:
            raise SceneError(f"mesh {self.meshes.ids[k]!r} does not rotate: its torque is kept for "
                             "rotating meshes only (motion kind = \"rotation\")", key="mesh",
                             value=self.meshes.ids[k])
        return self.meshes.torque[k].copy()

    def mesh_position(self, mesh) -> np.ndarray:
        """Vertex centroid of the mesh now (3,) [m]."""
        k = self._mesh_index(mesh)
        return self.meshes.centroid0[k] + self.meshes.offset[k]

    def mesh_velocity(self, mesh) -> np.ndarray:
        """Velocity of the mesh (3,) [m/s] (of its rotation centre for a rotating mesh: a point p of
        it moves at mesh_velocity + mesh_angular_velocity x (p - mesh_center))."""
        return self.meshes.velocity[self._mesh_index(mesh)].copy()

    def trimeshes(self) -> list:
        """The meshes as TriMesh objects at their current positions (scene mesh order)."""
        ms = self.meshes
        return [m.transformed(ms.rot[k], ms.centroid0[k], ms.offset[k]) if ms.turned[k]
                else m.translated(ms.offset[k]) for k, m in enumerate(ms.meshes)]

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy [J] (of the bodies, if any)."""
        if self.rb is not None:
            return self.rb.kinetic_energy()
        return float(0.5 * (self.m @ (self.v ** 2).sum(axis=1))
                     + 0.5 * (self.I @ (self.w ** 2).sum(axis=1)))

    def potential_energy(self) -> float:
        """Gravitational potential -sum m g.x [J] (bodies: -sum M g.X)."""
        if self.rb is not None:
            return float(-(self.rb.M @ (self.rb.X @ self.g)))
        return float(-(self.m @ (self.x @ self.g)))

    def elastic_energy(self) -> float:
        """Hertz elastic energy of the pair contacts, sum 8/15 E* sqrt(R*) delta^(5/2) [J]."""
        i, j, d = self.pair_geometry()
        dl = self.r[i] + self.r[j] - d
        k = dl > 0
        i, j, dl = i[k], j[k], dl[k]
        Es = self.tables.Estar[self.mat[i], self.mat[j]]
        Rs = self.r[i] * self.r[j] / (self.r[i] + self.r[j])
        return float((8.0 / 15.0 * Es * np.sqrt(Rs) * dl ** 2.5).sum())

    def pair_geometry(self):
        """Neighbour-list pairs (i, j) (scene indices, int64) and their centre distances d [m]
        (periodic: the image distance); touching where d < r_i + r_j."""
        if len(self.pi) == 0:
            return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
        i = self.pi.astype(np.int64)
        j = self.pj.astype(np.int64)
        dx = self.x[j] + self.shifts[self.pimg] - self.x[i]
        return i, j, np.sqrt((dx * dx).sum(axis=1))

    def contact_counts(self) -> tuple[int, int]:
        """(touching sphere pairs, touching sphere-triangle contacts) now."""
        i, j, d = self.pair_geometry()
        return int(np.count_nonzero(d < self.r[i] + self.r[j])), int(np.count_nonzero(self.now))

    @staticmethod
    def _check_saved_values(reader, spheres: dict, meshes: dict, bodies: dict) -> None:
        """Refuse (StateError naming the entry and its first bad value) a saved state whose
        positions [m], velocities [m/s], angular velocities [rad/s], forces, torques, contact
        histories and mesh motions are not finite (the spheres' also beyond a scene's limits:
        1e6 m for positions, 1e20 for the rest), or whose body orientations are not unit
        quaternions. spheres, meshes, bodies: {entry name: array} as read."""
        for name, a in spheres.items():
            if a.dtype.kind == "f":
                reader.finite(name, a)
                # bounded as a scene's numbers are: 1e300 N or m is finite but no state of a run
                big, what = ((LENGTH_MAX, "m of a position") if name == "x"
                             else (MAGNITUDE_MAX, "of a number in SI units"))
                reader.entries(name, a, np.abs(a) <= big, f"beyond the limit |x| <= {big:g} {what}")
        for name, a in meshes.items():
            # (a motion's parameters may be unbounded: a servo's max_velocity = inf, no limit)
            ok = ~np.isnan(a) if name == "mesh_par" else np.isfinite(a)
            reader.entries(name, a, ok, "not a finite number")
        for name, a in bodies.items():
            reader.finite(name, a)
        if "body_q" in bodies:
            q = bodies["body_q"]
            # the step divides q by its norm (4 squares, 3 sums, a sqrt, a division: each
            # component within 2.75 eps of a unit vector's); |q|^2 computed here adds 3.5 eps:
            # |q|^2 - 1 within 9 eps for every q the DEM writes
            norm2 = np.einsum("bi,bi->b", q, q)
            bad = ~(np.abs(norm2 - 1.0) <= 10 * EPS)
            if bad.any():
                b = int(np.argmax(bad))
                reader.check(f"{reader.prefix}body_q[{b}]", q[b].tolist(), False,
                             f"not a unit quaternion (|q|^2 - 1 = {norm2[b] - 1.0:.3g})")

    def contact_signature(self, meshes=None) -> tuple[int, int, int]:
        """(touching sphere pairs, touching sphere-triangle contacts of `meshes`, a 63-bit hash of
        the set of both) now, as plain ints; meshes: a list of mesh ids (default: every mesh).
        Equal signatures mean the same contacts (up to a hash collision, ~2^-63), whatever the
        internal order. One numba pass over the pair and wall lists, no sort: 0.6-1.2 ms on an FCC
        bed of 1e4 spheres (6.1e4 touching list pairs) on a 2-core machine under load 8-10, where
        contact_counts' numpy took 10-18 ms (to reproduce: time both on a DEM of
        gallery.fcc_bed(10000) after one step)."""
        ms = self.meshes
        if meshes is None:
            counted = np.ones(len(ms.tri), np.bool_)
        else:
            counted = np.isin(ms.mesh_of, [self._mesh_index(m) for m in meshes])
        npairs, nwalls, h = _contact_hash(self.x, self.r, self.pi, self.pj, self.pimg,
                                          self.shifts, self.tag, self.cp, self.ct, self.now,
                                          len(ms.tri), counted)
        return int(npairs), int(nwalls), int(h) & ((1 << 63) - 1)

    def contacts(self, mesh_order="electrodes"):
        """The current contacts in the electrics' form (contacts.PairContacts, WallContacts), scene
        particle indices: pairs i < j with centre distance d [m] (periodic: the image distance);
        wall contacts with particle, mesh index, closest point [m] and distance h [m]. mesh_order
        "electrodes" indexes scene.conductivity.meshes (what build_network expects), "scene" the
        scene's mesh list, a list of mesh ids that list (the heat baths)."""
        i, j, d = self.pair_geometry()
        k = d < self.r[i] + self.r[j]
        ti, tj = self.tag[i[k]], self.tag[j[k]]
        lo, hi = np.minimum(ti, tj), np.maximum(ti, tj)
        o = np.lexsort((hi, lo))
        shift = None
        if self.periodic.any():
            # j's image at x_j + shift; a pair reordered by tags sees i's image at -shift
            shift = self.shifts[self.pimg[k]] * np.where(ti < tj, 1.0, -1.0)[:, None]
            shift = shift[o]
        pairs = PairContacts(lo[o], hi[o], d[k][o], shift)
        ids = self.meshes.ids
        order = self._mesh_order(mesh_order, ids)
        # search the unmoved TriMesh (its grid is cached) with the centres taken into its body
        # frame (shifted back by the offset; turned back too for a rotating mesh), instead of
        # building a moved mesh at every call
        x = self.positions()
        r = self._scene_order(self.r)
        ms = self.meshes
        parts = []
        for c, mid in enumerate(order):
            k = ids.index(mid)
            off = ms.offset[k]
            if ms.turned[k]:
                w = wall_contacts(body_points(x, ms.rot[k], ms.centroid0[k], off), r, [ms.meshes[k]])
                w.point = world_points(w.point, ms.rot[k], ms.centroid0[k], off).reshape(-1, 3)
            else:
                w = wall_contacts(x - off, r, [ms.meshes[k]])
                w.point += off
            w.mesh[:] = c
            parts.append(w)
        if not parts:
            return pairs, WallContacts.empty()
        walls = WallContacts(*(np.concatenate([getattr(p, f) for p in parts])
                               for f in ("particle", "mesh", "point", "h")))
        return pairs, walls

    # --- saved state (restart files, FMU states) ------------------------------------------------
    # what a continued run needs to step on bit for bit: the arrays of the internal (sorted) order,
    # the neighbour and candidate lists with their contact history and reference positions, the
    # meshes' motion state, and the counters; masses, radii and materials follow from the tags
    _PARTICLE_STATE = ("x", "v", "w", "f", "tq", "xref")
    _PAIR_STATE = ("h", "hr")
    _WALL_STATE = ("wh", "whr", "cq")
    _MESH_STATE = ("offset", "velocity", "force", "offset_ref", "par")
    # the rotation state (walls.MeshSet), shapes per mesh; a state saved before rotating meshes
    # existed has none of them and loads with every mesh unturned
    _ROTATION_STATE = {"rot": (3, 3), "rot_ref": (3, 3), "pose0": (3, 4), "omega": (3,),
                       "pivot": (3,), "torque": (3,)}

    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays {name: ndarray}) of the DEM's state now, for `import_state`."""
        arrays = {k: getattr(self, k) for k in self._PARTICLE_STATE + self._PAIR_STATE
                  + self._WALL_STATE + ("tag", "pi", "pj", "pimg", "shifts", "cp", "ct", "was",
                                        "now", "dist")}
        ms = self.meshes
        arrays.update({f"mesh_{k}": getattr(ms, k) for k in self._MESH_STATE})
        arrays["mesh_kind"] = ms.kind
        arrays.update({f"mesh_{k}": getattr(ms, k) for k in self._ROTATION_STATE})
        arrays["mesh_turned"] = ms.turned
        if self.rb is not None:  # the bodies' state (their per-sphere arrays follow from the tags)
            arrays.update({f"body_{k}": getattr(self.rb, k) for k in BODY_STATE})
        plain = {"time": float(self.time), "steps": int(self.steps),
                 "n_builds": int(self.n_builds), "pending": bool(self._pending),
                 "dt": float(self.dt), "n": int(self.n), "timings": dict(self.timings)}
        return plain, arrays

    def import_state(self, plain: dict, reader) -> None:
        """Restore a state of `export_state` into this DEM, built from the same scene. reader: a
        state_file.Reader over the arrays (checked: dtypes, shapes, indices within range)."""
        value = reader.value
        n = self.n
        self._check_saved(plain, reader)
        tag = reader.index("tag", n, length=n)
        if len(np.unique(tag)) != n:
            reader.fail("entry 'tag' is not a permutation of the spheres")
        per = {k: reader.array(k, "f", shape=(n, 3), dtype=np.float64)
               for k in self._PARTICLE_STATE}
        pi = reader.index("pi", max(n, 1), dtype=np.int32)
        k = len(pi)
        shifts = reader.array("shifts", "f", shape=(None, 3), dtype=np.float64)
        pair = {"pi": pi, "pj": reader.index("pj", max(n, 1), dtype=np.int32, length=k),
                "pimg": reader.index("pimg", max(len(shifts), 1), dtype=np.int32, length=k),
                "h": reader.array("h", "f", shape=(k, 3), dtype=np.float64),
                "hr": reader.array("hr", "f", shape=(k if self.tables.rolling else 0, 3),
                                   dtype=np.float64)}
        ms = self.meshes
        cp = reader.index("cp", max(n, 1), dtype=np.int32)
        kc = len(cp)
        wall = {"cp": cp, "ct": reader.index("ct", max(len(ms.tri), 1), dtype=np.int32,
                                             length=kc),
                "was": reader.array("was", "iu", shape=(kc,), dtype=np.int8),
                "now": reader.array("now", "iu", shape=(kc,), dtype=np.int8),
                "dist": reader.array("dist", "f", shape=(kc,), dtype=np.float64),
                "wh": reader.array("wh", "f", shape=(kc, 3), dtype=np.float64),
                "whr": reader.array("whr", "f", shape=(kc, 3), dtype=np.float64),
                "cq": reader.array("cq", "f", shape=(kc, 3), dtype=np.float64)}
        M = len(ms)
        mesh = {k: reader.array(f"mesh_{k}", "f", shape=ms.par.shape if k == "par" else (M, 3),
                                dtype=np.float64) for k in self._MESH_STATE}
        kind = reader.index("mesh_kind", ROTATION + 1, length=M)
        rotation = None
        if reader.has("mesh_rot"):
            rotation = {k: reader.array(f"mesh_{k}", "f", shape=(M, *sh), dtype=np.float64)
                        for k, sh in self._ROTATION_STATE.items()}
            rotation["turned"] = reader.index("mesh_turned", 2, dtype=np.int8, length=M)
            for k in ("rot", "rot_ref", "pose0"):
                R = rotation[k][:, :, :3]
                err = np.abs(np.einsum("mji,mjk->mik", R, R) - np.eye(3)).max() if M else 0.0
                if M and not (err < 1e-9 and (np.linalg.det(R) > 0).all()):
                    reader.fail(f"entry 'mesh_{k}' holds a matrix that is not a rotation "
                                f"(|R^T R - I| = {err:.3g})")
        elif (kind == ROTATION).any():
            reader.fail("a rotating mesh, but no entry 'mesh_rot' (its rotation state)")
        body = {}
        if self.rb is not None:
            B = self.rb.n_bodies
            body = {k: reader.array(f"body_{k}", "f", shape=(B, 4 if k in ("q", "pq") else 3),
                                    dtype=np.float64) for k in BODY_STATE}
        self._check_saved_values(reader, {**per, **pair, **wall, "shifts": shifts},
                                 {**{f"mesh_{k}": a for k, a in mesh.items()},
                                  **{f"mesh_{k}": a for k, a in (rotation or {}).items()}},
                                 {f"body_{k}": a for k, a in body.items()})
        # derived per-sphere arrays, in the saved internal order
        order = np.argsort(self.tag)  # scene index -> internal slot of this (fresh) DEM
        derived = ("r", "m", "minv", "I", "iinv", "mat") + (
            self._BODY_SPHERE if self.rb is not None else ())
        for name in derived:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order][tag]))
        for k, a in body.items():
            getattr(self.rb, k)[:] = a
        self.tag = tag
        for name, a in {**per, **pair, **wall}.items():
            setattr(self, name, a)
        self.shifts = shifts
        for name, a in mesh.items():
            getattr(ms, name)[:] = a
        ms.kind[:] = kind
        if rotation is not None:
            for name, a in rotation.items():
                getattr(ms, name)[:] = a
        self.time = value(plain, "time", float, "dem")
        self.steps = value(plain, "steps", int, "dem")
        self.n_builds = value(plain, "n_builds", int, "dem")
        self._pending = value(plain, "pending", bool, "dem")
        self.timings = {str(a): float(b) for a, b in value(plain, "timings", dict,
                                                           "dem").items()}
