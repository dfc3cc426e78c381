"""Velocity Verlet for spheres (LAMMPS fix nve/sphere): two half kicks around one drift.

    v += dt/2 F/m,  w += dt/2 T/I,  x += dt v      (kick_drift, before the forces)
    F = sum of the chunk buffers + m g;  v += dt/2 F/m,  w += dt/2 T/I      (reduce_kick)

Velocity-dependent forces (damping, friction) see the half-step velocity, as in LAMMPS. Each update
is a per-particle kernel with a parallel and a serial driver (small systems: no thread launches).
The drivers are separate functions, not one function jitted twice: numba's cache keys by function,
so two variants of one function would overwrite each other's cached code.
"""

from __future__ import annotations

import numba as nb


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


@nb.njit(cache=True, parallel=True)
def kick_drift(x, v, w, f, t, minv, iinv, dt, xref, limit):
    """Half kick with the last forces f [N], torques t [N m], then a full drift of x [m]. Returns the
    number of spheres now farther than limit [m] from xref (the Verlet-list check, fused here to
    save a pass over the particles)."""
    c = 0
    for p in nb.prange(x.shape[0]):
        c += _kick_drift_one(p, x, v, w, f, t, minv, iinv, dt, xref, limit * limit)
    return c


@nb.njit(cache=True)
def kick_drift_serial(x, v, w, f, t, minv, iinv, dt, xref, limit):
    """Serial `kick_drift`."""
    c = 0
    for p in range(x.shape[0]):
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


@nb.njit(cache=True, parallel=True)
def reduce_kick(v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt):
    """Sum the per-chunk force and torque buffers (nc, N, 3) into f, t, add gravity g (3,) [m/s^2],
    then the second half kick."""
    for p in nb.prange(v.shape[0]):
        _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt)


@nb.njit(cache=True)
def reduce_kick_serial(v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt):
    """Serial `reduce_kick`."""
    for p in range(v.shape[0]):
        _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt)


@nb.njit(cache=True)
def _finish_start_one(p, x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref, lim2):
    _reduce_kick_one(p, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt)
    return _kick_drift_one(p, x, v, w, f, t, minv, iinv, dt, xref, lim2)


@nb.njit(cache=True, parallel=True)
def finish_and_start(x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref, limit):
    """`reduce_kick` of one step and `kick_drift` of the next in one pass: one parallel region (one
    barrier) less per step, which counts most when other processes share the cores. Returns the
    count of spheres beyond limit [m] from xref."""
    c = 0
    for p in nb.prange(x.shape[0]):
        c += _finish_start_one(p, x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref,
                               limit * limit)
    return c


@nb.njit(cache=True)
def finish_and_start_serial(x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref, limit):
    """Serial `finish_and_start`."""
    c = 0
    for p in range(x.shape[0]):
        c += _finish_start_one(p, x, v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt, xref,
                               limit * limit)
    return c
