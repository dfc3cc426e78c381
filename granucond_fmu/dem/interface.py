"""What the Simulation needs of a DEM engine, as a typing.Protocol: the built-in `engine.DEM` and
LAMMPS's `lammps_engine.LammpsDEM` both have it, and a third engine needs no more than this.

An engine is built from a scene (its constructor is the engine's own: settings, motions, heat) and
then steps on its own grid of fixed steps dt; between steps it gives its particles in scene
order, its contacts in the electrics' form, its meshes and its saved state. Nothing else of an
engine is used by the Simulation or the run's outputs (tests/dem/test_interface.py checks both
engines against this class and the Simulation's uses of an engine against its members).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:  # annotations only: the engines hold these, the Protocol does not build them
    import numpy as np

    from granucond_fmu.dem.walls import MeshMotion
    from granucond_fmu.geometry.contacts import PairContacts, WallContacts
    from granucond_fmu.geometry.mesh_contacts import TriMesh
    from granucond_fmu.thermal.conduction import HeatTransfer


@runtime_checkable
class DEMEngine(Protocol):
    """A DEM engine as the Simulation drives it. Arrays are numpy, in scene particle order (N
    spheres), SI units; a mesh is named by its scene id (str) or its index in the scene's list."""

    time: float
    """Time of the engine's grid now, steps * dt [s]."""
    steps: int
    """Steps taken since the start (or since the saved state's start) [-]."""
    dt: float
    """The fixed time step [s]."""
    n_builds: int
    """Neighbour-list builds so far [-]: a new build may have changed the contact set."""
    heat: HeatTransfer | None
    """The heat transfer stepped with the DEM (particle temperatures T (N,) [K], sources
    `source` (N,) [W], `settings.interval` DEM steps per heat step), or None without heat."""

    def step(self, n: int = 1) -> None:
        """Advance n steps of dt [s], with a heat step every heat.settings.interval steps."""

    def positions(self) -> np.ndarray:
        """Sphere centres (N, 3) [m]."""

    def velocities(self) -> np.ndarray:
        """Sphere velocities (N, 3) [m/s]."""

    def temperatures(self) -> np.ndarray:
        """Sphere temperatures (N,) [K] (heat transfer on)."""

    def update_scene(self) -> None:
        """Write the current centres into scene.particles.x (before a new electric solve)."""

    def contacts(self, mesh_order="electrodes") -> tuple[PairContacts, WallContacts]:
        """The touching pairs (i < j, centre distance d [m], periodic image shift [m]) and the
        sphere-mesh contacts (particle, mesh index into mesh_order, closest point [m], distance h
        [m]) now; mesh_order "electrodes" (scene.conductivity.meshes), "scene" or a list of ids."""

    def contact_signature(self, meshes=None) -> tuple[int, int, int]:
        """(touching pairs, touching sphere-mesh contacts of the mesh ids `meshes` (None: every
        mesh), a 63-bit hash of the set of both) now: equal signatures, the same contacts."""

    def set_motion(self, mesh, motion: MeshMotion) -> None:
        """Give the mesh (id or index) a new motion from now on, starting where it is."""

    def mesh_force(self, mesh) -> np.ndarray:
        """Force (3,) [N] of the bed on the mesh (id or index) in the last step."""

    def mesh_position(self, mesh) -> np.ndarray:
        """Vertex centroid (3,) [m] of the mesh (id or index) now."""

    def trimeshes(self) -> list[TriMesh]:
        """The meshes at their current positions, in scene mesh order."""

    def export_state(self) -> tuple[dict, dict]:
        """(plain JSON values, arrays {name: ndarray}) of the state now, for import_state."""

    def import_state(self, plain: dict, reader) -> None:
        """Restore a state of export_state into this engine, built from the same scene; reader:
        an io.state_file.Reader over the arrays (checks their dtypes, shapes and ranges)."""
