"""Sphere-mesh contacts in the DEM: candidate lists, the per-step contact rule, moving meshes.

A wall contact is a contact like any other (contact_model.contact) with R* = r and m* = m of the
sphere. Which (sphere, triangle) pairs touch follows mesh_contacts' rule (face, edge and vertex
contacts, each counted once across shared edges and vertices), evaluated every step with its kernels
on a candidate list: every triangle closer than r + skin at the last neighbour-list build. The list
stays complete while no sphere has moved more than skin/2 and no mesh vertex more than skin/2
(`mesh_far`; the engine rebuilds otherwise).

Each mesh keeps its triangles in its body frame (the scene's coordinates at t = 0) and a pose: a
rotation R (3, 3) about its start centroid c0 and an offset T [m] (the centroid's displacement), so
a body point q sits at R (q - c0) + c0 + T in the world. Contact geometry is computed for the sphere
centre taken into the body frame, q = R^T (x - c0 - T) + c0 (only x - T for a mesh that never
turned, R = I: the translating path of before, the same arithmetic), so no vertex is rewritten in
a step and the mesh's cached grid serves every candidate search: one 3x3 product per candidate
against rewriting every vertex and rebuilding the grid. Motions (`MeshMotion`): a prescribed
velocity, a prescribed oscillation along a direction, a servo that moves the mesh along a direction
until the bed pushes back with a target force (or pressure times area), or a rotation at angular
velocity omega about an axis through a centre that itself may move at a velocity. Every motion
starts from where the mesh is when it starts (at t = 0, at its `start` or at a timed change): the
pose is continuous, and an oscillation started at t_s from offset x_s follows
x(t) = x_s + A d [sin(2 pi f (t - t_s) + phase) - sin(phase)] (its velocity jumps to
A 2 pi f cos(phase) d at t_s); a mesh made "fixed" stops (velocity 0). A rotation started at t_s
with centre c_s, centre velocity v_c and angular velocity vector w = omega * axis turns every world
point p_s of the mesh to c(t) + Q(w (t - t_s)) (p_s - c_s), c(t) = c_s + v_c (t - t_s), Q the
Rodrigues rotation: evaluated from the start pose at every step (no integrated drift). The wall's
velocity at a contact point p is v_c + w x (p - c(t)) and enters the contact's relative velocity
(normal damping, tangential and rolling history); the bed's torque on a turning mesh about c(t) is
kept (mesh torque).

The tangential history of a contact that moves from one triangle to a neighbouring one (a sphere
sliding over a shared edge of a flat plate) is handed over when, in the same step, one candidate of
the same sphere and mesh stops touching and another starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from granucond_fmu.dem.contact_model import contact
from granucond_fmu.dem.state import MeshArrays
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.builds import by_size, two_builds
from granucond_fmu.geometry.mesh_contacts import (TriMesh, accept_contact, closest_on_triangle,
                                                  snap_region)
from granucond_fmu.scene.schema import MOTION
from granucond_fmu.scene.settings import scene_key, table_values

FIXED, VELOCITY, OSCILLATION, SERVO, ROTATION = 0, 1, 2, 3, 4
_KINDS = {"fixed": FIXED, "velocity": VELOCITY, "oscillation": OSCILLATION, "servo": SERVO,
          "rotation": ROTATION}


@dataclass
class MeshMotion:
    """How a mesh moves. SI units.

    kind = "fixed" | "velocity" | "oscillation" | "servo" | "rotation".
    velocity (3,) [m/s] for "velocity", and for "rotation" the velocity of its centre.
    For "rotation": axis (3,) (normalised here), angular_velocity omega [rad/s] (right-handed about
    axis), center (3,) [m] a point of the axis when the motion starts (world coordinates).
    direction (3,) (normalised here), amplitude [m], frequency [Hz], phase [rad] for "oscillation":
    displacement A [sin(2 pi f (t - t_s) + phase) - sin(phase)] along direction from the offset it
    had at its start t_s (params slots 6..9 hold t_s and that offset, set by DEM.set_motion).
    For "servo": direction = the way the mesh moves to press on the bed (e.g. (0, 0, -1) for a lid);
    target_force [N] or target_pressure [Pa] (then area [m^2], by default the mesh area projected on
    the direction); max_velocity [m/s], the speed far from the target; the mesh velocity is
    max_velocity * clip(gain * (F_target - F) / F_target, -1, 1) along direction, F = the force of the
    bed on the mesh against direction [N].
    The fields are the keys of [mesh.motion] with its defaults (scene.schema.MOTION, written there
    once); a MeshMotion built in Python without a kind is "fixed".
    """

    kind: str = scene_key(MOTION, "kind", default="fixed")
    velocity: tuple = scene_key(MOTION, "velocity", convert=tuple)
    direction: tuple = scene_key(MOTION, "direction", convert=tuple)
    amplitude: float = scene_key(MOTION, "amplitude")
    frequency: float = scene_key(MOTION, "frequency")
    phase: float = scene_key(MOTION, "phase")
    target_force: float | None = scene_key(MOTION, "target_force")
    target_pressure: float | None = scene_key(MOTION, "target_pressure")
    area: float | None = scene_key(MOTION, "area")
    max_velocity: float = scene_key(MOTION, "max_velocity")
    gain: float = scene_key(MOTION, "gain")
    axis: tuple = scene_key(MOTION, "axis", convert=tuple)
    angular_velocity: float = scene_key(MOTION, "angular_velocity")
    center: tuple | None = scene_key(MOTION, "center", convert=tuple)

    @classmethod
    def from_table(cls, motion: dict) -> "MeshMotion":
        """The motion of a checked [mesh.motion] table (Mesh.motion; its `start` is the
        Simulation's schedule, not the motion's)."""
        return cls(**table_values(cls, motion))

    def params(self, mesh: TriMesh, key: str = "motion") -> tuple[int, np.ndarray]:
        """(kind code, parameters (10,)) for the kernels; raises SceneError on a bad setting.
        Slots 6..9 (start time [s], offset at the start (3,) [m]) are 0: a motion from t = 0 at the
        mesh's start position; DEM.set_motion writes them for a motion that starts later. A
        rotation: slots 0..2 the centre's velocity [m/s], 3..5 the angular velocity vector
        omega * axis [rad/s], 6 its start time [s], 7..9 its centre at the start [m]."""
        if self.kind not in _KINDS:
            from granucond_fmu.errors import closest

            raise SceneError(f"mesh motion kind must be one of {sorted(_KINDS)}, got {self.kind!r}",
                             key=f"{key}.kind", value=self.kind,
                             hint=closest(self.kind, list(_KINDS)))
        code = _KINDS[self.kind]
        p = np.zeros(10)
        d = np.asarray(self.direction, float)
        if code in (OSCILLATION, SERVO):
            nd = float(np.linalg.norm(d))
            if not nd > 0:
                raise SceneError("mesh motion direction must be a non-zero vector",
                                 key=f"{key}.direction", value=self.direction)
            d = d / nd
        p[0:3] = d
        if code == VELOCITY:
            p[0:3] = np.asarray(self.velocity, float)
        elif code == OSCILLATION:
            p[3], p[4], p[5] = self.amplitude, self.frequency, self.phase
        elif code == SERVO:
            if (self.target_force is None) == (self.target_pressure is None):
                raise SceneError("a servo needs exactly one of target_force [N] and "
                                 "target_pressure [Pa]", key=f"{key}.target_force",
                                 value=self.target_force)
            if self.target_force is not None:
                target = float(self.target_force)
            else:
                area = self.area if self.area is not None else projected_area(mesh, d)
                if not area > 0:
                    raise SceneError("servo target_pressure needs an area > 0 [m^2]",
                                     key=f"{key}.area", value=area)
                target = float(self.target_pressure) * area
            if not target > 0:
                raise SceneError(f"servo target force must be > 0 [N], got {target!r}",
                                 key=f"{key}.target_force", value=target)
            if not self.max_velocity > 0:
                raise SceneError("servo max_velocity must be > 0 [m/s]",
                                 key=f"{key}.max_velocity", value=self.max_velocity)
            p[3], p[4], p[5] = target, self.max_velocity, self.gain
        elif code == ROTATION:
            a = np.asarray(self.axis, float).reshape(3)
            na = float(np.linalg.norm(a))
            if not (na > 0 and np.isfinite(a).all()):
                raise SceneError("mesh rotation axis must be a non-zero vector",
                                 key=f"{key}.axis", value=self.axis)
            om = float(self.angular_velocity)
            if not math.isfinite(om):
                raise SceneError("mesh rotation angular_velocity must be finite [rad/s]",
                                 key=f"{key}.angular_velocity", value=self.angular_velocity)
            if self.center is None:
                raise SceneError("a rotation needs center = [x, y, z] [m], a point of its axis",
                                 key=f"{key}.center", value=None)
            p[0:3] = np.asarray(self.velocity, float)
            p[3:6] = om * a / na
            p[7:10] = np.asarray(self.center, float).reshape(3)
        return code, p


def stl_mesh(mesh_id: str, path, material: str, scale: float = 1.0):
    """A scene Mesh from an STL file (ASCII or binary; coordinates times scale -> [m])."""
    from granucond_fmu.geometry.stl import read_stl
    from granucond_fmu.scene import Mesh

    return Mesh(mesh_id, read_stl(path, scale), material, file=str(path))


def projected_area(mesh: TriMesh, d) -> float:
    """Area [m^2] of the mesh projected on the plane normal to d (each triangle counted once)."""
    t = mesh.triangles
    c = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return float(0.5 * np.abs(c @ np.asarray(d, float)).sum())


@nb.njit(cache=True)
def rodrigues(wx, wy, wz, tau, Q):
    """The rotation Q (3, 3) by the angle |w| tau [rad] about w (3,) [rad/s] (Rodrigues:
    Q = cos I + sin K + (1 - cos) k k^T, k = w / |w|, K its cross-product matrix)."""
    nw = math.sqrt(wx * wx + wy * wy + wz * wz)
    for i in range(3):
        for j in range(3):
            Q[i, j] = 1.0 if i == j else 0.0
    if nw == 0.0:
        return
    kx, ky, kz = wx / nw, wy / nw, wz / nw
    th = nw * tau
    c = math.cos(th)
    s = math.sin(th)
    c1 = 1.0 - c
    Q[0, 0] = c + c1 * kx * kx
    Q[0, 1] = c1 * kx * ky - s * kz
    Q[0, 2] = c1 * kx * kz + s * ky
    Q[1, 0] = c1 * ky * kx + s * kz
    Q[1, 1] = c + c1 * ky * ky
    Q[1, 2] = c1 * ky * kz - s * kx
    Q[2, 0] = c1 * kz * kx - s * ky
    Q[2, 1] = c1 * kz * ky + s * kx
    Q[2, 2] = c + c1 * kz * kz


@nb.njit(cache=True)
def mesh_kinematics(ms, t, dt):
    """Advance the poses of the meshes ms (MeshArrays) over dt [s] to time t+dt: offsets (M, 3) [m],
    velocities (M, 3) [m/s], and for rotations the rotation rot (M, 3, 3), angular velocity omega
    (M, 3) [rad/s] and centre pivot (M, 3) [m], given the bed's force on each mesh ms.force (M, 3)
    [N] of the last step (for the servos)."""
    kind, par, force, off, vel = ms.kind, ms.par, ms.force, ms.offset, ms.velocity
    for k in range(kind.shape[0]):
        c = kind[k]
        if c != ROTATION:
            for a in range(3):
                ms.omega[k, a] = 0.0  # a rotation stopped by a timed change stops turning
        if c == FIXED:
            for a in range(3):
                vel[k, a] = 0.0  # a mesh stopped by a timed change must not drag its contacts
        elif c == VELOCITY:
            for a in range(3):
                vel[k, a] = par[k, a]
                off[k, a] += par[k, a] * dt
        elif c == OSCILLATION:
            # relative to its start (par[k, 6] [s], offset par[k, 7:10] [m]): no jump when it
            # starts late or is switched on by a timed change
            w = 2.0 * math.pi * par[k, 4]
            tau = t + dt - par[k, 6]
            s1 = math.sin(w * tau + par[k, 5]) - math.sin(par[k, 5])
            c1 = math.cos(w * tau + par[k, 5])
            for a in range(3):
                off[k, a] = par[k, 7 + a] + par[k, 3] * s1 * par[k, a]
                vel[k, a] = par[k, 3] * w * c1 * par[k, a]
        elif c == SERVO:
            push = -(force[k, 0] * par[k, 0] + force[k, 1] * par[k, 1] + force[k, 2] * par[k, 2])
            u = par[k, 5] * (par[k, 3] - push) / par[k, 3]
            u = min(1.0, max(-1.0, u))
            for a in range(3):
                vel[k, a] = par[k, 4] * u * par[k, a]
                off[k, a] += vel[k, a] * dt
        elif c == ROTATION:
            # from the pose at its start (rotation pose0[k, :, :3], centroid pose0[k, :, 3] [m]):
            # the turn Q of the angle |w| tau, exact at every step, no drift of summed increments
            tau = t + dt - par[k, 6]
            Q = np.empty((3, 3))
            rodrigues(par[k, 3], par[k, 4], par[k, 5], tau, Q)
            P = ms.pose0[k]
            for i in range(3):
                for j in range(3):
                    ms.rot[k, i, j] = Q[i, 0] * P[0, j] + Q[i, 1] * P[1, j] + Q[i, 2] * P[2, j]
            for a in range(3):
                ms.pivot[k, a] = par[k, 7 + a] + par[k, a] * tau
            for a in range(3):
                g = ms.pivot[k, a]
                for j in range(3):
                    g += Q[a, j] * (P[j, 3] - par[k, 7 + j])
                off[k, a] = g - ms.centroid0[k, a]
                vel[k, a] = par[k, a]
                ms.omega[k, a] = par[k, 3 + a]


@nb.njit(cache=True)
def mesh_far(ms, half_skin):
    """Has a vertex of a mesh of ms (MeshArrays) moved more than half_skin [m] since the last list
    build? A translating mesh: its offset's change. A turned mesh: the bound |dg| + |dR| rmax, dg
    the centroid's displacement, dR = R - R_ref (spectral norm |dR|_F / sqrt(2), exact for the
    difference of two rotations), rmax [m] the farthest vertex from the centroid."""
    off, offref = ms.offset, ms.offset_ref
    for k in range(off.shape[0]):
        d0 = off[k, 0] - offref[k, 0]
        d1 = off[k, 1] - offref[k, 1]
        d2 = off[k, 2] - offref[k, 2]
        d = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if ms.turned[k]:
            f2 = 0.0
            for i in range(3):
                for j in range(3):
                    e = ms.rot[k, i, j] - ms.rot_ref[k, i, j]
                    f2 += e * e
            d += math.sqrt(0.5 * f2) * ms.rmax[k]
        if d > half_skin:
            return True
    return False


def body_points(x, rot, c0, off):
    """Points x (n, 3) [m] (world) in the body frame of a mesh of rotation rot (3, 3), start
    centroid c0 (3,) and offset off (3,) [m]: R^T (x - c0 - off) + c0."""
    return (np.asarray(x, float) - c0 - off) @ rot + c0


def world_points(q, rot, c0, off):
    """Body-frame points q (n, 3) [m] of a mesh in the world: R (q - c0) + c0 + off."""
    return (np.asarray(q, float) - c0) @ rot.T + c0 + off


class MeshSet:
    """All meshes of the DEM as one set of arrays (triangle, edge, vertex ids offset per mesh), so one
    kernel serves them all. mesh_of (T,) the mesh of each global triangle; mat (M,) material index."""

    def __init__(self, meshes: list[TriMesh], materials: list[int], motions: list[MeshMotion],
                 ids: list[str]):
        self.meshes = meshes
        self.ids = ids
        M = len(meshes)
        self.mat = np.asarray(materials, np.int64).reshape(M)
        tri, mesh_of, faces, fedges, efs, efl, vfs, vfl, tol = ([] for _ in range(9))
        vo = eo = to = 0
        efs_o = vfs_o = 0
        for k, m in enumerate(meshes):
            nt = len(m)
            tri.append(m.triangle_view)
            mesh_of.append(np.full(nt, k, np.int64))
            faces.append(m.faces + vo)
            fedges.append(m.face_edges + eo)
            efs.append(m.edge_face_start[:-1] + efs_o)
            efl.append(m.edge_face + to)
            vfs.append(m.vertex_face_start[:-1] + vfs_o)
            vfl.append(m.vertex_face + to)
            tol.append(m.snap_tol)
            vo += len(m.vertices)
            eo += len(m.edges)
            to += nt
            efs_o += len(m.edge_face)
            vfs_o += len(m.vertex_face)
        cat = (lambda a, dt, shape: np.ascontiguousarray(np.concatenate(a), dt) if a
               else np.zeros(shape, dt))
        self.tri = cat(tri, np.float64, (0, 3, 3))
        self.mesh_of = cat(mesh_of, np.int64, (0,))
        self.faces = cat(faces, np.int64, (0, 3))
        self.face_edges = cat(fedges, np.int64, (0, 3))
        self.ef_start = np.append(cat(efs, np.int64, (0,)), efs_o).astype(np.int64)
        self.ef_list = cat(efl, np.int64, (0,))
        self.vf_start = np.append(cat(vfs, np.int64, (0,)), vfs_o).astype(np.int64)
        self.vf_list = cat(vfl, np.int64, (0,))
        self.tol = np.asarray(tol, float).reshape(M)
        self.good = (~np.concatenate([m.degenerate for m in meshes]) if meshes
                     else np.zeros(0, bool))
        self.kind = np.zeros(M, np.int64)
        self.par = np.zeros((M, 10))
        for k, (m, mo) in enumerate(zip(meshes, motions)):
            self.kind[k], self.par[k] = mo.params(m, key=f"mesh[{ids[k]}].motion")
        self.offset = np.zeros((M, 3))
        self.velocity = np.zeros((M, 3))
        self.force = np.zeros((M, 3))
        self.offset_ref = np.zeros((M, 3))
        self.centroid0 = np.array([m.vertices.mean(axis=0) for m in meshes]).reshape(M, 3)
        # the rotation state (module docstring): pose R, R at the last build, the pose at the start
        # of the motion [R_s | centroid g_s], angular velocity, centre, the bed's torque about it;
        # turned: the mesh has (or had) a rotation, and takes the kernels' rotating branch
        self.rot = np.tile(np.eye(3), (M, 1, 1))
        self.rot_ref = self.rot.copy()
        self.pose0 = np.zeros((M, 3, 4))
        self.pose0[:, :, :3] = np.eye(3)
        self.pose0[:, :, 3] = self.centroid0
        self.omega = np.zeros((M, 3))
        self.pivot = self.centroid0.copy()
        self.torque = np.zeros((M, 3))
        self.rmax = np.array([np.sqrt(((m.vertices - c) ** 2).sum(axis=1)).max()
                              for m, c in zip(meshes, self.centroid0)]).reshape(M)
        self.turned = (self.kind == ROTATION).astype(np.int8)
        rotating = self.turned == 1
        self.pivot[rotating] = self.par[rotating, 7:10]
        # the first forces (before any step) see the wall moving already
        self.omega[rotating] = self.par[rotating, 3:6]
        self.velocity[rotating] = self.par[rotating, 0:3]

    def __len__(self):
        return len(self.meshes)

    def arrays(self) -> MeshArrays:
        """The set's arrays as the step kernels take them (views, not copies)."""
        return MeshArrays(self.tri, self.mesh_of, self.faces, self.face_edges, self.ef_start,
                          self.ef_list, self.vf_start, self.vf_list, self.tol, self.mat, self.kind,
                          self.par, self.offset, self.offset_ref, self.velocity, self.force,
                          self.rot, self.rot_ref, self.pose0, self.omega, self.pivot, self.torque,
                          self.centroid0, self.rmax, self.turned)

    def candidates(self, x, r, skin):
        """(particle, triangle) int32 pairs (sorted by particle) with the triangle closer than
        r + skin [m] to the sphere centre, for the current poses (centres in each body frame)."""
        ps, ts = [], []
        for k, m in enumerate(self.meshes):
            glo, h, nc, cell_lo, start, entries, tbox = m.grid()
            base = int(np.flatnonzero(self.mesh_of == k)[0]) if len(m) else 0
            if self.turned[k]:
                xs = np.ascontiguousarray(body_points(x, self.rot[k], self.centroid0[k],
                                                      self.offset[k]))
            else:
                xs = np.ascontiguousarray(x - self.offset[k])
            cnt = np.zeros(len(x), np.int64)
            cand_pass = by_size(len(x), _cand_pass, _cand_pass_serial)
            cand_pass(xs, r, skin, m.triangle_view, tbox, glo, h, nc, cell_lo, start, entries, cnt, cnt,
                      np.empty(0, np.int64), False)
            off = np.zeros(len(x), np.int64)
            np.cumsum(cnt[:-1], out=off[1:])
            out = np.empty(int(cnt.sum()), np.int64)
            cand_pass(xs, r, skin, m.triangle_view, tbox, glo, h, nc, cell_lo, start, entries, cnt, off,
                      out, True)
            ps.append(np.repeat(np.arange(len(x)), cnt))
            ts.append(out + base)
        if not ps:
            return np.empty(0, np.int32), np.empty(0, np.int32)
        p = np.concatenate(ps)
        t = np.concatenate(ts)
        o = np.lexsort((t, p))
        return np.ascontiguousarray(p[o], np.int32), np.ascontiguousarray(t[o], np.int32)


def _cand_pass(x, radius, cutoff, tri, tbox, glo, h, nc, cell_lo, start, entries, counts, offsets,
               out, fill):
    """Count (fill=False) or list (fill=True) the triangles closer than r + cutoff to each sphere."""
    n = x.shape[0]
    for p in nb.prange(n):
        q = radius[p] + cutoff
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        c = 0
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        inside = True
        for a in range(3):
            flo = (x[p, a] - q - glo[a]) / h
            fhi = (x[p, a] + q - glo[a]) / h
            if not (flo < nc[a] and fhi >= 0.0):
                inside = False
                break
            lo[a] = 0 if flo < 0.0 else int(flo)
            hi[a] = nc[a] - 1 if fhi >= nc[a] else int(fhi)
        if inside:
            q2 = q * q
            for iz in range(lo[2], hi[2] + 1):
                for iy in range(lo[1], hi[1] + 1):
                    for ix in range(lo[0], hi[0] + 1):
                        cell = (iz * nc[1] + iy) * nc[0] + ix
                        for s in range(start[cell], start[cell + 1]):
                            t = entries[s]
                            # a triangle sits in every cell of its box: take it in the first one
                            if (ix != max(lo[0], cell_lo[t, 0]) or iy != max(lo[1], cell_lo[t, 1])
                                    or iz != max(lo[2], cell_lo[t, 2])):
                                continue
                            if (px + q < tbox[t, 0] or px - q > tbox[t, 3] or py + q < tbox[t, 1]
                                    or py - q > tbox[t, 4] or pz + q < tbox[t, 2]
                                    or pz - q > tbox[t, 5]):
                                continue
                            qx, qy, qz, _, _, _, _, _ = closest_on_triangle(tri, t, px, py, pz)
                            dx, dy, dz = px - qx, py - qy, pz - qz
                            if dx * dx + dy * dy + dz * dz < q2:
                                if fill:
                                    out[offsets[p] + c] = t
                                c += 1
        if not fill:
            counts[p] = c


# parallel and serial builds (builds.py): a small bed compiles and runs only the serial one
_cand_pass, _cand_pass_serial = two_builds(_cand_pass)


# The helpers of wall_forces take arrays, not the named tuples, and are inlined into it
# (inline="always": numba's IR, the arithmetic as written, no fastmath): on the rotating drum's
# 1078 candidates, an array taken out of a tuple per candidate made the kernel 5x slower
# (reference counts), and the contact test as a called function 3x (not inlined by LLVM, it
# stays in the loop); as here, the kernel takes the time it took in one piece (~0.1 ms a call).
@nb.njit(cache=True, inline="always")
def centre_in_body_frame(px, py, pz, mk, turned, rot, c0, off):
    """The sphere centre (px, py, pz) [m] in the body frame of mesh mk (poses: turned (M,),
    rot (M, 3, 3), start centroid c0 (M, 3) [m], offset off (M, 3) [m]): R^T (x - c0 - T) + c0
    for a turned mesh, x - T for one that never turned."""
    if turned[mk]:
        ax = px - c0[mk, 0] - off[mk, 0]
        ay = py - c0[mk, 1] - off[mk, 1]
        az = pz - c0[mk, 2] - off[mk, 2]
        qx = rot[mk, 0, 0] * ax + rot[mk, 1, 0] * ay + rot[mk, 2, 0] * az + c0[mk, 0]
        qy = rot[mk, 0, 1] * ax + rot[mk, 1, 1] * ay + rot[mk, 2, 1] * az + c0[mk, 1]
        qz = rot[mk, 0, 2] * ax + rot[mk, 1, 2] * ay + rot[mk, 2, 2] * az + c0[mk, 2]
    else:
        qx = px - off[mk, 0]
        qy = py - off[mk, 1]
        qz = pz - off[mk, 2]
    return qx, qy, qz


@nb.njit(cache=True, inline="always")
def hand_over_histories(s0, s1, ct, mesh_of, h, hr, was, now):
    """A contact of candidates s0..s1-1 (one sphere) that slides onto a neighbouring triangle of
    the same mesh keeps its tangential and rolling history h, hr (k, 3): moved from the candidate
    that stopped touching this step to the one that started (was of the old one: 2, handed over)."""
    for e in range(s0, s1):
        if now[e] == 1 and was[e] == 0:
            for e2 in range(s0, s1):
                if (was[e2] == 1 and now[e2] == 0 and mesh_of[ct[e2]] == mesh_of[ct[e]]):
                    for a in range(3):
                        h[e, a] = h[e2, a]
                        hr[e, a] = hr[e2, a]
                        h[e2, a] = 0.0
                        hr[e2, a] = 0.0
                    was[e2] = 2  # handed over
                    break


@nb.njit(cache=True, inline="always")
def wall_point_and_velocity(cx, cy, cz, mk, turned, rot, c0, off, mvel, piv, om):
    """(world contact point (3) [m], the wall's velocity there (3) [m/s], the point's arm about
    the pivot (3) [m], zero for a mesh that never turned) of the closest point (cx, cy, cz) [m]
    in the frame of mesh mk: R (c - c0) + c0 + T and v_c + omega x (c - pivot) (poses as in
    centre_in_body_frame; velocity mvel (M, 3) [m/s], pivot piv (M, 3) [m], om (M, 3) [rad/s])."""
    if turned[mk]:
        bx, by, bz = cx - c0[mk, 0], cy - c0[mk, 1], cz - c0[mk, 2]
        cx = rot[mk, 0, 0] * bx + rot[mk, 0, 1] * by + rot[mk, 0, 2] * bz + c0[mk, 0] \
            + off[mk, 0]
        cy = rot[mk, 1, 0] * bx + rot[mk, 1, 1] * by + rot[mk, 1, 2] * bz + c0[mk, 1] \
            + off[mk, 1]
        cz = rot[mk, 2, 0] * bx + rot[mk, 2, 1] * by + rot[mk, 2, 2] * bz + c0[mk, 2] \
            + off[mk, 2]
        rx, ry, rz = cx - piv[mk, 0], cy - piv[mk, 1], cz - piv[mk, 2]
        wvx = mvel[mk, 0] + (om[mk, 1] * rz - om[mk, 2] * ry)
        wvy = mvel[mk, 1] + (om[mk, 2] * rx - om[mk, 0] * rz)
        wvz = mvel[mk, 2] + (om[mk, 0] * ry - om[mk, 1] * rx)
    else:
        cx += off[mk, 0]
        cy += off[mk, 1]
        cz += off[mk, 2]
        wvx, wvy, wvz = mvel[mk, 0], mvel[mk, 1], mvel[mk, 2]
        rx = ry = rz = 0.0
    return cx, cy, cz, wvx, wvy, wvz, rx, ry, rz


@nb.njit(cache=True, inline="always")
def add_contact_loads(p, mk, fx, fy, fz, tx, ty, tz, mx, my, mz, nx, ny, nz, arm, rx, ry, rz,
                      turned, fp, tp, fmesh, tmesh):
    """Add a wall contact's force (fx, fy, fz) [N], tangential force (tx, ty, tz) [N] at lever arm
    arm [m] along the normal n and rolling torque (mx, my, mz) [N m] to sphere p (fp, tp); its
    reaction to mesh mk (fmesh) and, turned, the torque about the pivot at arm r [m] (tmesh)."""
    fp[p, 0] += fx
    fp[p, 1] += fy
    fp[p, 2] += fz
    tp[p, 0] += arm * (ny * tz - nz * ty) + mx
    tp[p, 1] += arm * (nz * tx - nx * tz) + my
    tp[p, 2] += arm * (nx * ty - ny * tx) + mz
    fmesh[mk, 0] -= fx
    fmesh[mk, 1] -= fy
    fmesh[mk, 2] -= fz
    if turned[mk]:
        # the bed's torque on the mesh about its centre, (c - pivot) x (-f)
        tmesh[mk, 0] -= ry * fz - rz * fy
        tmesh[mk, 1] -= rz * fx - rx * fz
        tmesh[mk, 2] -= rx * fy - ry * fx


@nb.njit(cache=True)
def wall_forces(s, wc, ms, law, dt):
    """Forces of the wall contacts among the candidates wc (WallList: cp particle, ct global
    triangle) on the spheres s (Spheres), added to chunk buffer 0 of s.fbuf, s.tbuf [N], [N m]; the
    reaction on each mesh of ms (MeshArrays) into ms.force (M, 3) [N] and, for a turned mesh, its
    torque about ms.pivot into ms.torque (M, 3) [N m] (both zeroed here). wc.was/now
    (k,) int8: the candidate touched in the last / this step; wc.dist (k,), wc.cq (k, 3) scratch
    [m]: the centre-to-mesh distance h and closest point (mesh frame) of the touching ones. law:
    ContactLaw, dt [s]. Serial: the candidates are few against the pairs. Per sphere (its
    candidates are consecutive in wc): which touch, the histories handed over, the forces."""
    x, v, w, r, m, mat = s.x, s.v, s.w, s.r, s.m, s.mat
    fp = s.fbuf[0]
    tp = s.tbuf[0]
    cp, ct, h, hr, was, now, dist, cq = wc.cp, wc.ct, wc.h, wc.hr, wc.was, wc.now, wc.dist, wc.cq
    tri, mesh_of, faces, face_edges = ms.tri, ms.mesh_of, ms.faces, ms.face_edges
    ef_start, ef_list, vf_start, vf_list = ms.ef_start, ms.ef_list, ms.vf_start, ms.vf_list
    tol, mmat, off, mvel, fmesh = ms.tol, ms.mat, ms.offset, ms.velocity, ms.force
    turned, rot, c0, piv, om, tmesh = ms.turned, ms.rot, ms.centroid0, ms.pivot, ms.omega, ms.torque
    Estar, Gstar, alpha, mu, mur, rolling = (law.Estar, law.Gstar, law.alpha, law.mu, law.mur,
                                             law.rolling)
    for k in range(fmesh.shape[0]):
        for a in range(3):
            fmesh[k, a] = 0.0
            tmesh[k, a] = 0.0
    nc = cp.shape[0]
    s0 = 0
    while s0 < nc:
        p = cp[s0]
        s1 = s0
        while s1 < nc and cp[s1] == p:
            s1 += 1
        px, py, pz = x[p, 0], x[p, 1], x[p, 2]
        rp = r[p]
        for e in range(s0, s1):
            t = ct[e]
            mk = mesh_of[t]
            qx, qy, qz = centre_in_body_frame(px, py, pz, mk, turned, rot, c0, off)
            cx, cy, cz, reg, kk, u, vv, ww = closest_on_triangle(tri, t, qx, qy, qz)
            dx, dy, dz = cx - qx, cy - qy, cz - qz
            d2 = dx * dx + dy * dy + dz * dz
            now[e] = 0
            if d2 < rp * rp and d2 > 0.0:
                reg, kk = snap_region(tri, t, cx, cy, cz, reg, kk, u, vv, ww, tol[mk])
                if accept_contact(tri, t, qx, qy, qz, reg, kk, faces, face_edges, ef_start, ef_list,
                                  vf_start, vf_list, tol[mk]) >= 0:
                    now[e] = 1
                    dist[e] = math.sqrt(d2)
                    cq[e, 0] = cx
                    cq[e, 1] = cy
                    cq[e, 2] = cz
        hand_over_histories(s0, s1, ct, mesh_of, h, hr, was, now)
        for e in range(s0, s1):
            if now[e] == 0:
                for a in range(3):
                    h[e, a] = 0.0
                    hr[e, a] = 0.0
                was[e] = 0
                continue
            was[e] = 1
            mk = mesh_of[ct[e]]
            hd = dist[e]
            cx, cy, cz, wvx, wvy, wvz, rx, ry, rz = wall_point_and_velocity(
                cq[e, 0], cq[e, 1], cq[e, 2], mk, turned, rot, c0, off, mvel, piv, om)
            nx = (cx - px) / hd
            ny = (cy - py) / hd
            nz = (cz - pz) / hd
            delta = rp - hd
            ox = rp * w[p, 0]
            oy = rp * w[p, 1]
            oz = rp * w[p, 2]
            vx = v[p, 0] - wvx + (oy * nz - oz * ny)
            vy = v[p, 1] - wvy + (oz * nx - ox * nz)
            vz = v[p, 2] - wvz + (ox * ny - oy * nx)
            a_ = mat[p]
            b_ = mmat[mk]
            fx, fy, fz, tx, ty, tz, mx, my, mz = contact(
                delta, nx, ny, nz, vx, vy, vz, w[p, 0] - om[mk, 0], w[p, 1] - om[mk, 1],
                w[p, 2] - om[mk, 2], Estar[a_, b_],
                Gstar[a_, b_], alpha[a_, b_], mu[a_, b_], mur[a_, b_], rp, m[p], h, hr, e, rolling,
                dt)
            add_contact_loads(p, mk, fx, fy, fz, tx, ty, tz, mx, my, mz, nx, ny, nz,
                              rp - 0.5 * delta, rx, ry, rz, turned, fp, tp, fmesh, tmesh)
        s0 = s1
