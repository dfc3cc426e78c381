"""Generated packings: lattices and chains of spheres, used by the gallery, the tests and the benchmarks."""

from __future__ import annotations

import math

import numpy as np


def fcc_block(n_target: int, radius: float, spacing_ratio: float = 0.999, jitter: float = 0.0,
              seed: int = 0, aspect=(1.0, 1.0, 1.0)):
    """Face-centred cubic block of about `n_target` spheres of `radius` [m].

    Nearest-neighbour distance = 2 radius spacing_ratio (< 1 makes every lattice neighbour overlap:
    12 contacts per interior sphere); `jitter` [m] is the half-width of a uniform random displacement
    of each centre. aspect scales the cell counts per axis. Returns centres (N, 3) [m] with the lowest
    sphere bottom at z = 0.
    """
    a = 2.0 * radius * spacing_ratio * np.sqrt(2.0)  # cubic cell edge
    asp = np.asarray(aspect, float)
    m = (n_target / 4.0 / np.prod(asp)) ** (1.0 / 3.0)
    nx, ny, nz = (max(1, int(round(m * s))) for s in asp)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    cells = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1).astype(float)
    x = (cells[:, None, :] + basis[None, :, :]).reshape(-1, 3) * a
    if jitter > 0.0:
        rng = np.random.default_rng(seed)
        x += rng.uniform(-jitter, jitter, x.shape)
    x[:, 2] += radius - x[:, 2].min()
    return x


def simple_cubic(nx: int, ny: int, nz: int, radius: float, spacing: float):
    """Simple-cubic lattice of nx*ny*nz spheres of `radius` [m] at centre spacing `spacing` [m];
    the lowest centres at z = spacing/2 so that plates at z = 0 and z = nz*spacing touch both ends."""
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    x = np.stack([ix.ravel(), iy.ravel(), iz.ravel()], axis=1) * spacing + spacing / 2.0
    return x.astype(float)


def jammed_periodic(n: int, radius: float, phi: float = 0.66, spread: float = 0.0, seed: int = 0,
                    iterations: int = 1500):
    """A random dense packing of n spheres in a cubic box periodic along x, y and z: random
    centres, radii uniform in radius (1 +- spread) [m], grown to their size over the first half of
    the iterations while the overlaps relax by steepest descent of the harmonic overlap energy
    sum (r_i + r_j - d)^2 (each step moves both spheres of a pair apart by a quarter of their
    overlap; soft-sphere jamming, O'Hern et al. 2003). At a nominal volume fraction phi = sum
    4/3 pi r^3 / L^3 above random close packing (~0.64) the spheres stay pressed together, the
    contact number ~6-7 per sphere. Deterministic from seed. Returns centres (n, 3) [m] in
    [0, L)^3, radii (n,) [m] and the box side L [m]."""
    from granucond_fmu.geometry.periodic import periodic_pairs

    rng = np.random.default_rng(seed)
    r_full = radius * (1.0 + rng.uniform(-spread, spread, n))
    L = float((4.0 / 3.0 * np.pi * np.sum(r_full ** 3) / phi) ** (1.0 / 3.0))
    x = rng.random((n, 3)) * L
    lo, hi, per = np.zeros(3), np.full(3, L), np.ones(3, bool)
    grow = max(1, iterations // 2)
    for it in range(iterations):
        r = r_full * min(1.0, 0.5 + 0.5 * it / grow)
        i, j, d, shift = periodic_pairs(x, r, lo, hi, per)
        b = x[j] + shift - x[i]
        d = np.where(d > 0.0, d, 1e-12 * radius)
        push = (0.25 * (r[i] + r[j] - d) / d)[:, None] * b
        dx = np.zeros_like(x)
        for c in range(3):
            dx[:, c] = (np.bincount(j, push[:, c], minlength=n)
                        - np.bincount(i, push[:, c], minlength=n))
        x = np.mod(x + dx, L)
    return x, r_full, L


def drum_half_fill(rd: float, length: float, rp: float, seed: int = 1, packing: float = 0.56):
    """Centres (N, 3) [m] and radii (N,) [m] of spheres half filling a drum of radius rd [m], axis
    z from 0 to length [m], gravity along -y: radii uniform in [0.9, 1] rp, on a jittered
    hexagonal lattice of spacing 2.1 rp, the lowest N points, N from the settled packing fraction
    `packing` (0.56, measured in the drums of tests/dem/test_walls_rotation.py) of half the drum's
    volume. The start of the rotating-drum test and example."""
    rng = np.random.default_rng(seed)
    a = 2.1 * rp
    pts = []
    for iz, z in enumerate(np.arange(1.05 * rp, length - rp, a)):
        for iy, y in enumerate(np.arange(-rd + 1.1 * rp, 0.7 * rd, a * math.sqrt(3) / 2)):
            for x in np.arange(-rd + 0.5 * a * ((iy + iz) % 2), rd, a):
                if math.hypot(x, y) < rd - 1.2 * rp:
                    pts.append((x, y, z))
    pts = np.array(pts)
    r3 = (1.0 ** 4 - 0.9 ** 4) / (4 * 0.1) * rp ** 3  # the mean r^3 of the uniform radii
    n = int(round(packing * 0.5 * math.pi * rd * rd * length / (4.0 / 3.0 * math.pi * r3)))
    pts = pts[np.argsort(pts[:, 1], kind="stable")[:n]]
    x = pts + rng.uniform(-0.02, 0.02, pts.shape) * rp
    return x, rp * rng.uniform(0.9, 1.0, len(x))
