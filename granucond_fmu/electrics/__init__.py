"""Electrics: electrode boundary conditions, the reduced Kirchhoff system and its certified solution.

`system` (grounded_components: which nodes a conducting path joins to a voltage electrode, the
one analysis the SPICE netlist shares; ElectricSystem: floating clusters, current electrodes as
unknown nodes, refinement, certification checks, and the public check_values / span / state_from /
solution the port relation builds on; ElectricState: potentials, edge currents, mesh currents),
`ports` (the k-by-k port relation from k basis solves: superposition on an unchanged network),
`probes` (the seed's `calculate` probes), `heating` (P = beta R I^2 per contact, shared to
particles) and `homogenization` (the effective conductivity tensor of a periodic cell: unit-field
solves with periodic fluctuations, no electrodes). It may import `network`, `solvers`, `scene` and `errors`; never the DEM, the I/O or
the Simulation.
"""
