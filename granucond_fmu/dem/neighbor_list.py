"""Verlet list with a skin on top of neighbors.py's cell binning, periodic images, history carried.

The list holds every pair (i < j) whose surfaces are closer than `skin` [m] at the build; it stays
valid until some sphere has moved more than skin/2 (two spheres approaching each other close at most
the skin). Periodic axes are handled by ghost copies (LAMMPS's way, geometry/periodic.py, which the
static contact search shares): a pair of an owner i with a ghost of j is the entry (i, j, image) with j
displaced by shifts[image] [m].

Per-entry contact history (tangential displacement, rolling torque) is matched to the new list by the
particle tags (the scene's particle indices, which the spatial sort permutes), its sign flipped when the
order of the two tags changed.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from granucond_fmu.geometry.neighbors import cell_keys

# the list's periodic images: where they live since the static search shares them (re-exported)
from granucond_fmu.geometry.periodic import build_pairs  # noqa: F401


def spatial_order(x, cell):
    """Permutation sorting spheres by cell (size `cell` [m], z-major) for cache locality."""
    lo = x.min(axis=0)
    nc = np.floor((x.max(axis=0) - lo) / cell).astype(np.int64) + 1
    return np.argsort(cell_keys(x, lo, float(cell), nc), kind="stable")


def carry_history(old_keys, old_hist, new_keys, new_sign):
    """History rows for the new entries: those of the old entries with the same key (tag pair), times
    new_sign (-1 where the tag order of the pair is reversed against the stored orientation); 0 for new
    contacts. old_keys must be sorted; old_hist (k, c) already in the stored (tag-ordered) orientation.
    """
    c = old_hist.shape[1]
    out = np.zeros((len(new_keys), c))
    if len(old_keys) == 0 or len(new_keys) == 0:
        return out
    pos = np.searchsorted(old_keys, new_keys)
    pos = np.minimum(pos, len(old_keys) - 1)
    hit = old_keys[pos] == new_keys
    out[hit] = old_hist[pos[hit]] * new_sign[hit, None]
    return out


def pair_keys(tag, i, j, ntag):
    """Keys (int64) of pairs by tags (lower tag first) and the sign (+1 if tag[i] < tag[j])."""
    ti = tag[i].astype(np.int64)
    tj = tag[j].astype(np.int64)
    lo = np.minimum(ti, tj)
    hi = np.maximum(ti, tj)
    return lo * ntag + hi, np.where(ti < tj, 1.0, -1.0)

