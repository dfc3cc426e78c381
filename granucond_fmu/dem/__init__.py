"""The DEM: spheres and moving meshes with Hertz-Mindlin-Tsuji contacts, velocity Verlet in time.

    DEM(scene, DEMSettings(...), motions={mesh_id: MeshMotion(...)}, heat=HeatSettings(...))

One file per physics family: `normal` (Hertz, Tsuji), `tangential` (Mindlin, Coulomb), `rolling`
(EPSD2), composed in `contact_model`; `neighbor_list` (Verlet list on geometry's cell binning),
`walls` (mesh contacts and motion), `integrate` (velocity Verlet), `timestep` (Rayleigh limit),
`engine` (the DEM object and its step loop), `interface` (`DEMEngine`, what the Simulation
needs of an engine, which engine.DEM and lammps_engine.LammpsDEM both have); `state` (the array groups the kernels take); the
parallel and serial numba builds of one kernel source come from `granucond_fmu.geometry.builds`. Per-material-pair values come from
`granucond_fmu.materials`. Insertion lives in `granucond_fmu.geometry.insertion`, heat transfer in
`granucond_fmu.thermal`, the throughput benchmark in `granucond_fmu.bench.dem`. It may import
`geometry`, `scene`, `materials`, `thermal` and `errors`; never the electrics, the I/O, the
Simulation or the CLI.
"""

from granucond_fmu.dem.engine import DEM, DEMSettings
from granucond_fmu.dem.walls import MeshMotion, stl_mesh

__all__ = ["DEM", "DEMSettings", "MeshMotion", "stl_mesh"]
