"""Generated electrode meshes: plates, boxes and cylinder walls as triangles (m, 3, 3) [m].

Orientation convention: the right-hand normal (v1 - v0) x (v2 - v0) of every triangle points into the
region where the particles are (above a plate, inside a box or cylinder). Contact detection only uses
the geometry, but the convention lets a consumer tell the particle side of a wall.

Shared vertices are computed by the same expression on both sides, so neighbouring triangles share
bit-identical vertices and `TriMesh` welds them exactly.
"""

from __future__ import annotations

import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}


def _grid_quads(p0, u, v, n_u: int, n_v: int, flip: bool) -> np.ndarray:
    """Triangles of the parallelogram p0 + s u + t v, s, t in [0, 1], split n_u x n_v, 2 per cell.

    Normal u x v (or the opposite when flip). Every quad is cut along the same diagonal, so an
    interior vertex is shared by 6 triangles.
    """
    s = np.arange(n_u + 1) / n_u
    t = np.arange(n_v + 1) / n_v
    P = p0[None, None, :] + s[:, None, None] * u[None, None, :] + t[None, :, None] * v[None, None, :]
    a = P[:-1, :-1].reshape(-1, 3)
    b = P[1:, :-1].reshape(-1, 3)
    c = P[1:, 1:].reshape(-1, 3)
    d = P[:-1, 1:].reshape(-1, 3)
    if flip:
        t1 = np.stack([a, c, b], axis=1)
        t2 = np.stack([a, d, c], axis=1)
    else:
        t1 = np.stack([a, b, c], axis=1)
        t2 = np.stack([a, c, d], axis=1)
    return np.concatenate([t1, t2], axis=0)


def plate(center, size_x: float, size_y: float, normal_axis: str = "z", n: int = 1,
          flip: bool = False) -> np.ndarray:
    """A flat rectangle of size_x x size_y [m] centred at `center` [m], normal along `normal_axis`.

    The in-plane axes are cyclic: normal z -> (x, y), normal x -> (y, z), normal y -> (z, x); size_x
    is along the first, size_y along the second. Split into n x n squares of 2 triangles each
    (2 n^2 triangles). Normals point to +normal_axis (the particle side), -normal_axis when flip.
    """
    ax = _AXES[normal_axis]
    e1 = np.zeros(3)
    e2 = np.zeros(3)
    e1[(ax + 1) % 3] = size_x
    e2[(ax + 2) % 3] = size_y
    c = np.asarray(center, dtype=np.float64)
    p0 = c - 0.5 * e1 - 0.5 * e2
    return _grid_quads(p0, e1, e2, int(n), int(n), flip)


def box(lo, hi, open_top: bool = False, n: int = 1) -> np.ndarray:
    """The 6 (or 5 with open_top) faces of the box [lo, hi] [m], normals pointing inward.

    Each face is split n x n into 2 n^2 triangles; 12 n^2 triangles for a closed box. Adjacent faces
    share their boundary vertices exactly.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    d = hi - lo
    ex, ey, ez = np.diag(d)
    faces = [
        _grid_quads(lo, ex, ey, n, n, False),                       # floor z = lo, normal +z
        _grid_quads(lo, ey, ez, n, n, False),                       # x = lo, normal +x
        _grid_quads(lo + ex, ey, ez, n, n, True),                   # x = hi, normal -x
        _grid_quads(lo, ez, ex, n, n, False),                       # y = lo, normal +y
        _grid_quads(lo + ey, ez, ex, n, n, True),                   # y = hi, normal -y
    ]
    if not open_top:
        faces.append(_grid_quads(lo + ez, ex, ey, n, n, True))     # lid z = hi, normal -z
    return np.concatenate(faces, axis=0)


def cylinder(center_xy, radius: float, z0: float, z1: float, segments: int = 48,
             caps: bool = False, n_z: int = 1) -> np.ndarray:
    """The side wall of the cylinder of `radius` [m] about the vertical axis at center_xy [m], z0..z1.

    A prism of `segments` flat facets (vertices on the circle), split into n_z rings; 2 segments n_z
    triangles. The facets are inscribed: the wall is at distance radius cos(pi / segments) from the
    axis at the facet middles. Normals point inward (toward the axis). caps=True adds the floor disc
    at z0 (normal +z) and the lid disc at z1 (normal -z) as triangle fans around the axis point.
    """
    cx, cy = (float(v) for v in center_xy)
    phi = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)], axis=1)
    nxt = np.roll(np.arange(segments), -1)  # the last facet closes on vertex 0, bit-identical
    z = z0 + (z1 - z0) * np.arange(n_z + 1) / n_z
    tris = []
    for k in range(n_z):
        za, zb = z[k], z[k + 1]
        a = np.column_stack([ring, np.full(segments, za)])
        b = np.column_stack([ring[nxt], np.full(segments, za)])
        c = np.column_stack([ring[nxt], np.full(segments, zb)])
        d = np.column_stack([ring, np.full(segments, zb)])
        # outward would be (a, b, c) (counter-clockwise seen from outside); inward is reversed
        tris.append(np.stack([a, c, b], axis=1))
        tris.append(np.stack([a, d, c], axis=1))
    if caps:
        for zc, up in ((z0, True), (z1, False)):
            a = np.column_stack([ring, np.full(segments, zc)])
            b = np.column_stack([ring[nxt], np.full(segments, zc)])
            o = np.tile([cx, cy, zc], (segments, 1))
            # (o, a, b) is counter-clockwise seen from above: normal +z
            tris.append(np.stack([o, a, b], axis=1) if up else np.stack([o, b, a], axis=1))
    return np.concatenate(tris, axis=0)
