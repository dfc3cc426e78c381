"""Generated packings: lattices and chains of spheres, used by the gallery, the tests and the benchmarks."""

from __future__ import annotations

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
