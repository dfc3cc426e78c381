"""Joule heating of the contacts: P = beta R I^2 = beta G dV^2 [W] (seed, eq. 2), shared to particles.

A particle-particle contact gives half of its heat to each of its two spheres; a wall contact gives
all of it to its sphere (the mesh is a heat sink of its own, not a particle).
"""

from __future__ import annotations

import numpy as np


def contact_heat(G, current, beta):
    """Heat [W] of contacts of conductance G [S] carrying current [A]: beta I^2 / G (0 where G = 0)."""
    G = np.asarray(G, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.asarray(beta, float) * np.asarray(current, float) ** 2 / G
    return np.where(G > 0, p, 0.0)


def particle_heat(n_particles, pi, pj, pair_heat, wp, wall_heat):
    """Heat source per sphere [W]: half of each pair contact's heat to each side, all of a wall
    contact's heat to its sphere."""
    q = np.zeros(n_particles)
    # bincount of an empty list is int64: add into a float array
    q += np.bincount(pi, weights=0.5 * pair_heat, minlength=n_particles)
    q += np.bincount(pj, weights=0.5 * pair_heat, minlength=n_particles)
    q += np.bincount(wp, weights=wall_heat, minlength=n_particles)
    return q
