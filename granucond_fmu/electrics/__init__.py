"""Electrics: electrode boundary conditions, the reduced Kirchhoff system and its certified solution.

`system` (ElectricSystem: components, floating clusters, current electrodes as unknown nodes,
refinement, certification checks; ElectricState: potentials, edge currents, mesh currents),
`ports` (the k-by-k port relation from k basis solves: superposition on an unchanged network),
`probes` (the seed's `calculate` probes) and `heating` (P = beta R I^2 per contact, shared to
particles). It may import `network`, `solvers`, `scene` and `errors`; never the DEM, the I/O or
the Simulation.
"""
