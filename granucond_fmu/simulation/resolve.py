"""When the contact network must be built and solved again: the re-solve policy, in one place.

A moving bed's network is rebuilt and solved again when
* the DEM has rebuilt its neighbour list since the last build (as the seed does);
* a contact has opened or closed (the DEM's contact signature changed: a lid loading a bed forms
  its contacts within microns, long before anything moves by a skin distance);
* a particle has moved more than `skin_distance` [m] since the last build;
* a contact's conductance has changed by more than `conductance_tolerance` (relative) since the
  last build, the contacts the same (a lid pressing a bed deepens every overlap long before any
  sphere moves by a skin distance: the resistance of a soft bed fell 13-28 % unseen);
and, with rho(T), its conductances are made again (same contacts) when a conducting sphere's
resistivity has moved more than `resistivity_tolerance` (relative) since they were made.
A change of electrode values on an unchanged network is not a re-solve: the port relation gives it
by superposition (electrics/ports.py).

The triggers are measured against the network that heats the particles (the reference: the last
build whose solve fed the heat sources, `fed`) and checked on the DEM's grid only, every CHUNK
steps counted from step 0 (simulation.py `_advance_dem`), so that the solves that heat, and with
them the heat, do not depend on how a host or a run cuts time. At a communication point (an FMU
step's end, a probes row, a restart file) the network is built and solved again whenever the DEM
has stepped since the last build (steps_built), whatever the triggers say: the outputs there are
those of the packing there. That solve is reported, not fed: it heats only when a host's new
electrode values are then set on it (a change the host makes, at its time).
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
        # the reference, the build that heats: particle centres [m], neighbour-list builds,
        # contact signature and DEM steps (None: unknown, a static bed) at that build
        self.x_solved = None
        self.builds_solved = -1
        self.signature_solved = None
        self.steps_solved = None
        # the last build (a communication point's, when it is not the reference), with the
        # spheres' resistivities its conductances were made with (None without rho(T))
        self.last = None
        self.steps_built = None

    def signature(self, dem):
        """The DEM's contact set that the network is built from, as three plain ints (touching
        pairs, touching sphere-triangle contacts of the electrodes, a hash of the set): it changes
        when one contact opens while another closes, which counts miss, and not for a contact with
        a mesh that is no electrode (a die wall)."""
        return dem.contact_signature(self.electrode_ids)

    def built(self, dem, x: np.ndarray, rho=None) -> None:
        """A network was built now, of the particles at x (N, 3) [m] (dem: None for a static
        bed), its conductances of the sphere resistivities rho (N,) [Ohm m] (None: without
        rho(T)); it becomes the reference when its solve feeds the heat (`fed`)."""
        self.steps_built = int(dem.steps) if dem is not None else None
        self.last = (x, dem.n_builds if dem is not None else 0, self.steps_built,
                     self.signature(dem) if dem is not None else None, rho)

    @property
    def rho_built(self):
        """The spheres' resistivities (N,) [Ohm m] the last build's conductances were made of
        (None: without rho(T), or remade on the reference's contacts)."""
        return self.last[4] if self.last is not None else None

    def rebased(self) -> None:
        """The last network is the reference's, its conductances made again (rho(T))."""
        self.last = (self.x_solved, self.builds_solved, self.steps_solved,
                     self.signature_solved, None)
        self.steps_built = self.steps_solved

    def fed(self) -> None:
        """The last build's solve feeds the heat now: it is the reference from now on (and its
        resistivities those that the resistivity tolerance is measured from)."""
        if self.last is None:
            return
        x, self.builds_solved, self.steps_solved, self.signature_solved, rho = self.last
        self.x_solved = x
        if rho is not None and self.resistivity is not None:
            self.resistivity.rho_solved = rho

    def network_due(self, dem) -> bool:
        """True when the DEM's bed has changed the network since the last build."""
        if dem.n_builds != self.builds_solved:
            return True
        if self.signature(dem) != self.signature_solved:
            return True
        moved = dem.positions() - self.x_solved
        return float(np.sqrt((moved * moved).sum(axis=1)).max(initial=0.0)) > self.skin_distance

    def drifted(self, old, new, tolerance: float) -> bool:
        """True when the network `new` (ContactNetwork of the packing now) differs from `old`,
        the one solved: other contacts, or a conductance G [S] of a pair or a wall contact
        changed by more than `tolerance` relative to the old one. The DEM lists the contacts
        in a fixed order (lexicographic by sphere), so the same contacts align."""
        if not (np.array_equal(old.pi, new.pi) and np.array_equal(old.pj, new.pj)
                and np.array_equal(old.wp, new.wp) and np.array_equal(old.wm, new.wm)):
            return True
        for a, b in ((old.G, new.G), (old.wG, new.wG)):
            if len(a) and (np.abs(b - a) > tolerance * np.abs(a)).any():
                return True
        return False

    def conductances_due(self, rho: np.ndarray) -> bool:
        """True when the spheres' resistivities rho (N,) [Ohm m] have moved more than the
        resistivity tolerance since the network's conductances were made."""
        rc = self.resistivity
        return rc.change(rho) > rc.tolerance

    # --- saved state ---------------------------------------------------------------------------
    def export_state(self) -> tuple[dict, dict]:
        values = {"builds_solved": int(self.builds_solved),
                  "signature_solved": plain(self.signature_solved),
                  "steps_solved": self.steps_solved}
        arrays = {"x_solved": np.asarray(self.x_solved)} if self.x_solved is not None else {}
        if self.last is not None:
            x, builds, steps, sig, rho = self.last
            values["last_build"] = {"builds": int(builds), "steps": steps,
                                    "signature": plain(sig)}
            if x is not None:
                arrays["x_built"] = np.asarray(x)
            if rho is not None:
                arrays["rho_built"] = np.asarray(rho)
        return values, arrays

    def import_state(self, d: dict, reader, n: int) -> None:
        self.builds_solved = reader.value(d, "builds_solved", int, "sim")
        self.signature_solved = from_plain(d.get("signature_solved"))
        steps = d.get("steps_solved")  # absent in states written before it was kept: unknown
        self.steps_solved = reader.value(d, "steps_solved", int, "sim") if steps is not None else None
        self.x_solved = (reader.array("x_solved", "f", shape=(n, 3), dtype=float)
                         if reader.has("x_solved") else None)
        # the last build (absent in an older state: the reference, as that GranuCond had it)
        self.last = (self.x_solved, self.builds_solved, self.steps_solved,
                     self.signature_solved, None)
        lb = d.get("last_build")
        if lb is not None:
            lb = reader.value(d, "last_build", dict, "sim")
            steps = lb.get("steps")
            self.last = (reader.array("x_built", "f", shape=(n, 3), dtype=float)
                         if reader.has("x_built") else None,
                         reader.value(lb, "builds", int, "last_build"),
                         reader.value(lb, "steps", int, "last_build") if steps is not None
                         else None,
                         from_plain(lb.get("signature")),
                         reader.array("rho_built", "f", shape=(n,), dtype=float)
                         if reader.has("rho_built") else None)
        self.steps_built = self.last[2]
