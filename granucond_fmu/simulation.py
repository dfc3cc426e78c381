"""`Simulation`: the one object that the CLI, the FMU and the validation suite drive.

This part holds the static bed: contacts -> network -> electrics -> heating. It builds what the scene
needs and nothing more (no heating arrays without enable_electric_heating, no solve with
solve_system = no) and keeps the assembled system, so that a new solve with changed electrode values
costs only a warm-started solve.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import heating, probes
from .electrics import ElectricState, ElectricSystem
from .network import ContactNetwork, build_network


@dataclass
class Result:
    """A solved static bed: the network, its electric state, heat [W] and timings [s]."""

    network: ContactNetwork
    state: ElectricState
    pair_heat: np.ndarray | None
    wall_heat: np.ndarray | None
    particle_heat: np.ndarray | None
    particle_potential: np.ndarray
    joule_power: float  # electric power dissipated in the contacts, sum R I^2 [W]
    heating_power: float | None  # Joule heat written to the particles, sum beta R I^2 [W]
    electric_resistance: float | None
    probes: dict
    timings: dict


class Simulation:
    """A scene and the state that solving it has produced."""

    def __init__(self, scene, *, log=None):
        self.scene = scene
        self.log = log if (log is not None and scene.conductivity.verbose) else None
        self.network: ContactNetwork | None = None
        self.system: ElectricSystem | None = None
        self.result: Result | None = None
        self.timings: dict = {}

    def electrode_values(self) -> np.ndarray:
        """Electrode values in mesh order: V for voltage meshes, A for current ones (0: zero-current)."""
        return np.array([m.voltage if m.kind == "voltage" else (m.current or 0.0)
                         for m in self.scene.electrodes()])

    def build(self) -> ContactNetwork:
        """Detect contacts, build the network and assemble its Kirchhoff system."""
        t = time.perf_counter()
        self.network = build_network(self.scene)
        self.timings["network"] = time.perf_counter() - t
        c = self.scene.conductivity
        kinds = ["voltage" if m.kind == "voltage" else "current" for m in self.scene.electrodes()]
        self.system = ElectricSystem(self.network, kinds, solver=c.solver,
                                     tol=c.hypre_convergence_tolerance,
                                     maxiter=c.hypre_max_iterations, log=self.log,
                                     full_output=c.hypre_full_output)
        self.timings["assembly"] = self.system.assembly_seconds
        return self.network

    def solve(self, values=None) -> Result | None:
        """Solve the bed for electrode values (default: those of the scene). With
        solve_system = no the network is built but nothing is solved and no heat is made: None."""
        if self.system is None:
            self.build()
        if not self.scene.conductivity.solve_system:
            self.result = None
            return None
        values = self.electrode_values() if values is None else np.asarray(values, float)
        state = self.system.solve(values)
        self.timings["solver_setup"] = state.setup_seconds
        self.timings["solve"] = state.solve_seconds
        net = self.network
        n_particles = len(self.scene.particles.radius)
        pot = np.full(n_particles, np.nan)
        ok = net.node_of_particle >= 0
        pot[ok] = state.potential[net.node_of_particle[ok]]
        pair_heat = wall_heat = qp = heat = None
        if self.scene.conductivity.enable_electric_heating:
            pair_heat = heating.contact_heat(net.G, state.current, net.beta)
            wall_heat = heating.contact_heat(net.wG, state.wall_current, net.wbeta)
            qp = heating.particle_heat(n_particles, net.pi, net.pj, pair_heat, net.wp, wall_heat)
            heat = float(pair_heat.sum() + wall_heat.sum())
        self.result = Result(network=net, state=state, pair_heat=pair_heat, wall_heat=wall_heat,
                             particle_heat=qp, particle_potential=pot,
                             joule_power=state.joule_power_unit, heating_power=heat,
                             electric_resistance=probes.bed_resistance(state),
                             probes=probes.evaluate(self.scene.calculate, state),
                             timings=dict(self.timings))
        return self.result
