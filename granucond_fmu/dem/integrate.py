"""Velocity Verlet for spheres (LAMMPS fix nve/sphere): two half kicks around one drift.

    v += dt/2 F/m,  w += dt/2 T/I,  x += dt v      (kick_drift, before the forces)
    F = sum of the chunk buffers + m g;  v += dt/2 F/m,  w += dt/2 T/I      (reduce_kick)

Velocity-dependent forces (damping, friction) see the half-step velocity, as in LAMMPS. Each update
is a per-particle kernel under a loop over the spheres (s: state.Spheres), written once and built
twice (builds.py): parallel (`kick_drift`, ...) and serial (`kick_drift_serial`, ...: small systems,
no thread launches).
"""

from __future__ import annotations

import numba as nb

from granucond_fmu.geometry.builds import two_builds


@nb.njit(cache=True)
def _kick_drift_one(p, x, v, w, f, t, minv, iinv, dt, xref, lim2):
    h = 0.5 * dt
    d2 = 0.0
    for k in range(3):
        v[p, k] += h * f[p, k] * minv[p]
        w[p, k] += h * t[p, k] * iinv[p]
        x[p, k] += dt * v[p, k]
        dd = x[p, k] - xref[p, k]
        d2 += dd * dd
    return 1 if d2 > lim2 else 0


def kick_drift(s, dt, limit):
    """Half kick with the last forces s.f [N], torques s.tq [N m], then a full drift of s.x [m].
    Returns the number of spheres now farther than limit [m] from s.xref (the Verlet-list check,
    fused here to save a pass over the particles)."""
    x, v, w, f, t, minv, iinv, xref = s.x, s.v, s.w, s.f, s.tq, s.minv, s.iinv, s.xref
    c = 0
    for p in nb.prange(x.shape[0]):
        c += _kick_drift_one(p, x, v, w, f, t, minv, iinv, dt, xref, limit * limit)
    return c


@nb.njit(cache=True)
def _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt):
    h = 0.5 * dt
    nc = fbuf.shape[0]
    for k in range(3):
        fs = fbuf[0, p, k]
        ts = tbuf[0, p, k]
        for c in range(1, nc):
            fs += fbuf[c, p, k]
            ts += tbuf[c, p, k]
        fs += m[p] * g[k]
        f[p, k] = fs
        t[p, k] = ts
        v[p, k] += h * fs * minv[p]
        w[p, k] += h * ts * iinv[p]


def reduce_kick(s, dt):
    """Sum the per-chunk force and torque buffers s.fbuf, s.tbuf (nc, N, 3) into s.f, s.tq, add
    gravity s.g (3,) [m/s^2], then the second half kick over dt [s]."""
    v, w, f, t, fbuf, tbuf, m, minv, iinv, g = (s.v, s.w, s.f, s.tq, s.fbuf, s.tbuf, s.m, s.minv,
                                                s.iinv, s.g)
    for p in nb.prange(v.shape[0]):
        _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt)


@nb.njit(cache=True)
def _finish_start_one(p, x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref, lim2):
    _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt)
    return _kick_drift_one(p, x, v, w, f, t, minv, iinv, dt, xref, lim2)


def finish_and_start(s, dt, limit):
    """`reduce_kick` of one step and `kick_drift` of the next in one pass: one parallel region (one
    barrier) less per step, which counts most when other processes share the cores. Returns the
    count of spheres beyond limit [m] from s.xref."""
    x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, xref = (s.x, s.v, s.w, s.f, s.tq, s.fbuf, s.tbuf,
                                                         s.m, s.minv, s.iinv, s.g, s.xref)
    c = 0
    for p in nb.prange(x.shape[0]):
        c += _finish_start_one(p, x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref,
                               limit * limit)
    return c


kick_drift, kick_drift_serial = two_builds(kick_drift)
reduce_kick, reduce_kick_serial = two_builds(reduce_kick)
finish_and_start, finish_and_start_serial = two_builds(finish_and_start)
