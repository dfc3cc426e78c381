"""Velocity Verlet for spheres (LAMMPS fix nve/sphere): two half kicks around one drift.

    v += dt/2 F/m,  w += dt/2 T/I,  x += dt v      (kick_drift, before the forces)
    F = sum of the chunk buffers + m g;  v += dt/2 F/m,  w += dt/2 T/I      (reduce_kick)

Velocity-dependent forces (damping, friction) see the half-step velocity, as in LAMMPS.
"""

from __future__ import annotations

import numba as nb


def _kick_drift_py(x, v, w, f, t, minv, iinv, dt, xref, limit):
    """Half kick with the last forces f [N], torques t [N m], then a full drift of x [m]. Returns the
    number of spheres now farther than limit [m] from xref (the Verlet-list check, fused here to
    save a pass over the particles)."""
    h = 0.5 * dt
    lim2 = limit * limit
    c = 0
    for p in nb.prange(x.shape[0]):
        d2 = 0.0
        for k in range(3):
            v[p, k] += h * f[p, k] * minv[p]
            w[p, k] += h * t[p, k] * iinv[p]
            x[p, k] += dt * v[p, k]
            dd = x[p, k] - xref[p, k]
            d2 += dd * dd
        if d2 > lim2:
            c += 1
    return c


def _reduce_kick_py(v, w, f, t, fbuf, tbuf, m, minv, iinv, g, dt):
    """Sum the per-chunk force and torque buffers (nc, N, 3) into f, t, add gravity g (3,) [m/s^2],
    then the second half kick."""
    h = 0.5 * dt
    nc = fbuf.shape[0]
    for p in nb.prange(v.shape[0]):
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


kick_drift = nb.njit(cache=True, parallel=True)(_kick_drift_py)
kick_drift_serial = nb.njit(cache=True)(_kick_drift_py)  # small systems: no thread launches


reduce_kick = nb.njit(cache=True, parallel=True)(_reduce_kick_py)
reduce_kick_serial = nb.njit(cache=True)(_reduce_kick_py)  # small systems: no thread launches
