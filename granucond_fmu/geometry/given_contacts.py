"""Sphere-sphere contacts given by another DEM engine (a LAMMPS/LIGGGHTS `dump local` of
`compute pair/local`): the pairs are the engine's, the geometry (centre distance, periodic image)
is computed here from the positions, the same way as the contact search computes it."""

from __future__ import annotations

import numpy as np

from granucond_fmu.geometry.contacts import PairContacts, pair_contacts


def given_pair_contacts(x, radius, i, j, box=None, touching=True) -> PairContacts:
    """PairContacts of the sphere index pairs (i, j) (i < j) with centres x (N, 3) [m], radii (N,)
    [m]: d [m] to the nearest image of j in the periodic box `box` = (lo (3,), hi (3,), periodic
    (3,)) or None, and the image shift (a lattice vector: j's image sits at x_j + shift), computed
    as geometry.periodic.periodic_pairs does (b = x_j + shift - x_i), so that a pair both find has
    the same d to the last bit. touching: keep only the pairs with d < r_i + r_j (a neighbour list
    also holds pairs within its cutoff that do not touch)."""
    x = np.asarray(x, float)
    r = np.asarray(radius, float)
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    shift = None
    if box is not None and np.any(box[2]):
        per = np.asarray(box[2], bool)
        side = np.where(per, np.asarray(box[1], float) - np.asarray(box[0], float), 0.0)
        k = np.zeros((len(i), 3))
        # minimum image: the box sides are at least twice the reach (periodic.check_box)
        k[:, per] = -np.round((x[j][:, per] - x[i][:, per]) / side[per])
        shift = k * side
        b = x[j] + shift - x[i]
    else:
        b = x[j] - x[i]
    d = np.sqrt((b * b).sum(axis=1))
    if touching:
        keep = d < r[i] + r[j]
        i, j, d = i[keep], j[keep], d[keep]
        shift = shift[keep] if shift is not None else None
    return PairContacts(i, j, d, shift)


def static_pair_contacts(x, radius, pairs=None, box=None) -> PairContacts:
    """The sphere-sphere contacts of spheres at rest, centres x (N, 3) [m], radii (N,) [m]: the
    index pairs another engine gave, pairs = (i (M,), j (M,)), with their geometry from the
    positions (given_pair_contacts), or, pairs None, the contact search (contacts.pair_contacts);
    both in the periodic box `box` = (lo (3,) [m], hi (3,) [m], periodic (3,) bool) or None."""
    if pairs is not None:
        return given_pair_contacts(x, radius, pairs[0], pairs[1], box)
    return pair_contacts(x, radius, box)
