"""The contact network: contacts with materials become conductances G = 1/(rho_c s + f) [S] (the
wire law G = A_c / (alpha l_c rho), or Holm's constriction with an optional film).

`electrical_contact` holds the contact laws (area models, wire lengths, Holm, the conductance) as
pure functions beside one fused numba kernel; `build` turns the contacts of a scene (from the DEM, a
packing file or another engine) into a `ContactNetwork` of particle-particle and particle-mesh
edges (`scene_contacts` unpacks a static scene for the contact geometry), and
`update_resistivity` gives its conductances at new resistivities; `resistivity` decides
when rho(T) needs a new solve and stops a thermal runaway; `assembly` writes its weighted Laplacian
as CSR. It may import `geometry`, `scene`,
`materials` and `errors`; never the electrics, the solvers, the DEM or anything above them.
"""

from granucond_fmu.network.build import ContactNetwork, build_network, electrode_trimeshes

__all__ = ["ContactNetwork", "build_network", "electrode_trimeshes"]
