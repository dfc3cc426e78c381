"""The bed at one moment as plain arrays: what a frame writer needs, built by
`Simulation.snapshot()` and handed to the run's observers (io.vtk_series writes it as .vtp files).

SI units: positions and contact line ends in m, velocities in m/s, radii in m, potentials in V,
heat in W, temperatures in K, conductances in S, currents in A. The arrays may be the
Simulation's own (not copies): an observer that keeps a snapshot beyond its call copies them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ContactLines:
    """One contact network as lines: line c runs from a[c] to b[c] (k, 3) [m] (sphere centre i to
    sphere centre j, or sphere centre to the wall contact point); ids (k, 2) int64 the two ends
    (spheres i, j, or sphere and electrode index in the network's mesh order); conductance (k,)
    [S]; current (k,) [A], signed (from i to j, from the electrode into the sphere)."""

    a: np.ndarray
    b: np.ndarray
    ids: np.ndarray
    conductance: np.ndarray
    current: np.ndarray


@dataclass(frozen=True)
class Snapshot:
    """The bed at time [s]: positions (N, 3) [m], velocities (N, 3) [m/s] (zero for a static bed),
    radius (N,) [m]; potential (N,) [V] (NaN for a floating sphere, all NaN before the first
    solve), stored under the name `potential_name` (`<conductivity id>_potential`); heat (N,) [W]
    the Joule heat per sphere, None when electric heating is off (zero before the first solve);
    temperature (N,) [K] or None without heat transfer; the particle and wall contact networks
    (None before the first solve); meshes: the triangles (m_k, 3, 3) [m] of every mesh at its
    current position, in scene order."""

    time: float
    positions: np.ndarray
    velocities: np.ndarray
    radius: np.ndarray
    potential_name: str
    potential: np.ndarray
    heat: np.ndarray | None
    temperature: np.ndarray | None
    particle_contacts: ContactLines | None
    wall_contacts: ContactLines | None
    meshes: list

    @property
    def n(self) -> int:
        """The number of spheres."""
        return len(self.positions)
