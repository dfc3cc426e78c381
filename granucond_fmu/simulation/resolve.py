"""When the contact network must be built and solved again: the re-solve policy, in one place.

A moving bed's network is rebuilt and solved again when
* the DEM has rebuilt its neighbour list since the last build (as the seed does);
* a contact has opened or closed (the DEM's contact signature changed: a lid loading a bed forms
  its contacts within microns, long before anything moves by a skin distance);
* a particle has moved more than `skin_distance` [m] since the last build;
and, with rho(T), its conductances are made again (same contacts) when a conducting sphere's
resistivity has moved more than `resistivity_tolerance` (relative) since they were made.
A change of electrode values on an unchanged network is not a re-solve: the port relation gives it
by superposition (electrics/ports.py).
"""

from __future__ import annotations

import numpy as np

from granucond_fmu.io.state_file import from_plain, plain


class ResolvePolicy:
    """The DEM's state at the last network build (positions [m], neighbour-list builds, contact
    signature) and the triggers measured against it."""

    def __init__(self, skin_distance: float, electrode_ids: list, resistivity=None):
        self.skin_distance = skin_distance  # [m]
        self.electrode_ids = list(electrode_ids)
        self.resistivity = resistivity  # network.resistivity.ResistivityCoupling, or None
        self.x_solved = None  # particle centres at the last build [m]
        self.builds_solved = -1
        self.signature_solved = None

    def signature(self, dem):
        """The DEM's contact set that the network is built from, as three plain ints (touching
        pairs, touching sphere-triangle contacts of the electrodes, a hash of the set): it changes
        when one contact opens while another closes, which counts miss, and not for a contact with
        a mesh that is no electrode (a die wall)."""
        return dem.contact_signature(self.electrode_ids)

    def built(self, dem, x: np.ndarray) -> None:
        """The network was built now, of the particles at x (N, 3) [m] (dem: None for a static
        bed)."""
        self.x_solved = x
        self.builds_solved = dem.n_builds if dem is not None else 0
        self.signature_solved = self.signature(dem) if dem is not None else None

    def network_due(self, dem) -> bool:
        """True when the DEM's bed has changed the network since the last build."""
        if dem.n_builds != self.builds_solved:
            return True
        if self.signature(dem) != self.signature_solved:
            return True
        moved = dem.positions() - self.x_solved
        return float(np.sqrt((moved * moved).sum(axis=1)).max(initial=0.0)) > self.skin_distance

    def conductances_due(self, rho: np.ndarray) -> bool:
        """True when the spheres' resistivities rho (N,) [Ohm m] have moved more than the
        resistivity tolerance since the network's conductances were made."""
        rc = self.resistivity
        return rc.change(rho) > rc.tolerance

    # --- saved state ---------------------------------------------------------------------------
    def export_state(self) -> tuple[dict, dict]:
        values = {"builds_solved": int(self.builds_solved),
                  "signature_solved": plain(self.signature_solved)}
        return values, ({"x_solved": np.asarray(self.x_solved)} if self.x_solved is not None
                       else {})

    def import_state(self, d: dict, reader, n: int) -> None:
        self.builds_solved = reader.value(d, "builds_solved", int, "sim")
        self.signature_solved = from_plain(d.get("signature_solved"))
        self.x_solved = (reader.array("x_solved", "f", shape=(n, 3), dtype=float)
                         if reader.has("x_solved") else None)
