"""The compact DEM core: spheres and moving meshes with Hertz-Mindlin-Tsuji contacts (issue 3).

    DEM(scene, DEMSettings(...), motions={mesh_id: MeshMotion(...)}, heat=HeatSettings(...))

One file per physics family: normal.py (Hertz, Tsuji), tangential.py (Mindlin, Coulomb), rolling.py
(EPSD2), composed in contact_model.py; neighbor_list.py (Verlet list on neighbors.py's binning),
walls.py (mesh contacts and motion), integrate.py (velocity Verlet), timestep.py, insertion.py,
engine.py (the DEM object), bench.py (`granucond bench dem`).
"""

from .engine import DEM, DEMSettings
from .insertion import BoxRegion, CylinderRegion, Insertion, SizeDistribution, insert
from .walls import MeshMotion, stl_mesh
from ..scene import read_particles_csv  # particles from a CSV file, the electrics' format
from ..heat import HeatSettings

__all__ = ["DEM", "DEMSettings", "MeshMotion", "Insertion", "BoxRegion", "CylinderRegion",
           "SizeDistribution", "insert", "stl_mesh", "read_particles_csv", "HeatSettings"]
