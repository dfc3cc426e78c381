"""Geometry: where spheres and triangles are and which of them touch, in plain numpy arrays [m].

STL reading and writing (`stl`), generated meshes (`primitives`: plate, box, cylinder), the
sphere-triangle closest-point search with face/edge/vertex regions counted once (`mesh_contacts`),
cell-binned sphere pairs (`neighbors`), periodic boxes (`periodic`: image shifts, ghosts, the
pairs of a periodic packing, shared by the DEM), the pair and wall contacts of a packing (`contacts`),
lattice and jammed periodic packings (`packings`), random or lattice insertion in a region (`insertion`),
the mass, centre and inertia of a union of overlapping spheres (`multisphere`: exact spheres and
lenses, `sphere_overlaps`; the region where three or more overlap, `triple_overlaps`); and
`builds`, the parallel and serial numba builds of one kernel source that every stage with parallel
loops uses (the lowest stage that holds such loops). It knows nothing of materials, scenes or electrics: it may import numpy, scipy, numba and
`granucond_fmu.errors` only.
"""
