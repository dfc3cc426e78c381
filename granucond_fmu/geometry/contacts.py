"""Geometric contacts of a static packing: sphere-sphere and sphere-mesh, as plain arrays.

These carry geometry only (who touches whom, how deep, where); the contact network turns them into
conductances. A network built from another DEM engine's contact output skips this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from granucond_fmu.geometry.neighbors import sphere_pairs
from granucond_fmu.geometry.periodic import periodic_pairs


@dataclass
class PairContacts:
    """Sphere-sphere contacts: i < j sphere indices, centre distance d [m] (< ri + rj); in a
    periodic box the distance to j's nearest image, which sits at x_j + shift (shift (k, 3) [m], a
    lattice vector of the box; None: no periodic box, every shift zero)."""

    i: np.ndarray
    j: np.ndarray
    d: np.ndarray
    shift: np.ndarray | None = None


@dataclass
class WallContacts:
    """Sphere-mesh contacts: sphere index, mesh index, closest point (k, 3) [m], centre distance h [m]."""

    particle: np.ndarray
    mesh: np.ndarray
    point: np.ndarray
    h: np.ndarray

    @staticmethod
    def empty():
        return WallContacts(np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3)),
                            np.empty(0))


def pair_contacts(x, radius, box=None) -> PairContacts:
    """Every overlapping pair of spheres (centres x [m], radii [m]); box: None, or (lo (3,) [m],
    hi (3,) [m], periodic (3,) bool) of a periodic box, whose pairs across a periodic face get the
    image distance and their image shift (periodic.periodic_pairs, the DEM's ghost images)."""
    if box is not None and np.any(box[2]):
        return PairContacts(*periodic_pairs(x, radius, *box))
    i, j, d = sphere_pairs(x, radius, 0.0)
    return PairContacts(i, j, d)


@nb.njit(cache=True)
def _box_mask(x, r, lo, hi):
    """True for the spheres (centres x [m], radii r [m]) whose bounding box meets [lo, hi]."""
    out = np.empty(x.shape[0], np.bool_)
    for p in range(x.shape[0]):
        ok = True
        for k in range(3):
            if x[p, k] + r[p] < lo[k] or x[p, k] - r[p] > hi[k]:
                ok = False
                break
        out[p] = ok
    return out


def _near_box(x, radius, vertices) -> np.ndarray:
    """Indices (increasing) of the spheres whose bounding box meets the vertices' bounding box,
    widened by a rounding margin (so that no touching sphere is left out)."""
    if len(vertices) == 0:
        return np.zeros(0, np.int64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    pad = 1e-9 * (float(np.max(np.abs(np.r_[lo, hi]))) + float(radius.max(initial=0.0))) + 1e-300
    return np.flatnonzero(_box_mask(np.ascontiguousarray(x), np.ascontiguousarray(radius + pad),
                                    lo, hi))


def wall_contacts(x, radius, meshes) -> WallContacts:
    """Every contact of a sphere with a mesh of `meshes` (a list of TriMesh), each counted once per
    mesh feature (face, or a shared edge or vertex), tagged with the position of the mesh in the list."""
    from granucond_fmu.geometry.mesh_contacts import sphere_mesh_contacts

    x = np.asarray(x, float)
    radius = np.broadcast_to(np.asarray(radius, float), (len(x),))
    parts = []
    for m, mesh in enumerate(meshes):
        # only spheres whose bounding box meets the mesh's can touch it: a plate under a bed of
        # 1e6 spheres meets one layer of them (the search over all cost 0.3 s at 1e6)
        near = _near_box(x, radius, np.asarray(mesh.vertices, float))
        c = sphere_mesh_contacts(x[near], radius[near], mesh, 0.0)
        parts.append(WallContacts(near[np.asarray(c.particle, np.int64)],
                                  np.full(len(c.particle), m, np.int64),
                                  np.asarray(c.point, float).reshape(-1, 3),
                                  np.asarray(c.distance, float)))
    if not parts:
        return WallContacts.empty()
    return WallContacts(*(np.concatenate([getattr(p, f) for p in parts])
                          for f in ("particle", "mesh", "point", "h")))
