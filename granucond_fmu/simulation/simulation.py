"""`Simulation`: the one object that the CLI, the FMU and the validation suite drive.

It orchestrates; each piece of state has one owner (docs/architecture.md):
* the DEM engine (dem/interface.py `DEMEngine`: the built-in one or LAMMPS), when something moves,
  or the heat transfer of a static bed (thermal/), when asked for;
* the electrics (`ElectricBed`: network, Kirchhoff system, port basis, electrode values, result);
* the re-solve policy (`ResolvePolicy`: when the network must be built and solved again);
* the timed changes (`Timeline`: [[modify]] and motions that start later);
* the energy ledger (`EnergyLedger`: electric = stored + baths + owed);
* saving and restoring it all (`saved_state`: each part serializes itself).

It models only what the scene needs: a static bed takes no DEM steps; no heating arrays without
enable_electric_heating; no solve with solve_system = no; a change of electrode values on an
unchanged network is a superposition of the port basis, not a solve.

Public API (what the CLI, the FMU and the validation suite use):
    sim = Simulation(scene); sim.initialize()
    sim.advance(t_end)                 # to time t_end [s]
    sim.step(t_end, inputs)            # the FMU's step: advance + outputs, the fast path chosen here
    sim.UNCHANGED                      # what step returns when nothing changed
    sim.outputs(inputs)                # the FMU's outputs for new inputs at the current time
    sim.set_electrode(mesh_id, value)  # V of a voltage electrode, A of a current electrode
    sim.set_electrodes(values)         # all of them at once (electrode order)
    sim.probe_values()                 # dict of the probes.csv columns
    sim.temperature_stats()            # (mean, max) particle temperature [K]
    sim.port_conductances()            # (k, k) dI/dV [S] of the electrodes
    sim.port_outputs(values)           # electrode V, I, power, resistance for other values, O(k^2)
    sim.energy_balance()               # the energy ledger [J]
    sim.get_state() / sim.set_state(blob)   # everything, as a data-only .npz (io/state_file.py)
    sim.scene, sim.time, sim.values, sim.result   # the scene, the clock [s], electrode values
    sim.electrode_ids, sim.electrode_kind(mesh_id)   # the electrodes and their kinds
    sim.snapshot()                     # plain arrays of the bed now, for the writers
    sim.solve()                        # static: solve now and return a Result
"""

from __future__ import annotations

import math
import time
import numpy as np

from granucond_fmu.errors import SceneError, SimulationError
from granucond_fmu.geometry.contacts import wall_contacts
from granucond_fmu.network.scene_contacts import scene_pair_contacts
from granucond_fmu.io.state_file import scene_hash
from granucond_fmu.network.build import ContactNetwork, build_network, electrode_trimeshes
from granucond_fmu.network.build import update_resistivity
from granucond_fmu.network.resistivity import ResistivityCoupling
from granucond_fmu.simulation import dynamics, saved_state
from granucond_fmu.simulation.probe_row import probe_row
from granucond_fmu.simulation.snapshot import snapshot
from granucond_fmu.simulation.electric_bed import (ElectricBed, PortOutputs, Result,
                                                    electrode_power, electrode_values)
from granucond_fmu.simulation.ledger import EnergyLedger
from granucond_fmu.simulation.resolve import ResolvePolicy
from granucond_fmu.simulation import stepping
from granucond_fmu.simulation.stepping import StepOutputs, StepPolicy
from granucond_fmu.simulation.timeline import Timeline

__all__ = ["CHUNK", "PortOutputs", "Result", "Simulation", "StepOutputs", "electrode_power"]

CHUNK = 50  # DEM steps between the re-solve checks (on multiples of it: see _advance_dem)


class Simulation:
    """A scene and everything its advance has produced (see the module docstring)."""

    def __init__(self, scene, *, log=None, want_ports: bool = False):
        self.scene = scene
        self._scene_hash = None  # of the scene as it starts: see scene_hash
        self.log = log if (log is not None and scene.conductivity.verbose) else None
        self.user_log = log
        self.timings: dict = {"network": 0.0, "assembly": 0.0, "solver_setup": 0.0,
                              "solve": 0.0, "dem": 0.0, "heat": 0.0}
        self.time = 0.0
        self._inner_time = None  # inside an advance: the time a chunk of DEM steps ends at [s]
        self.dem = None
        self.heat = None
        self.resumed = False  # True once a state of get_state() has been restored
        self.initialized = False
        self._static_contacts = None  # (pairs, walls) of a static bed, found once
        self.resistivity = ResistivityCoupling(scene) if ResistivityCoupling.active(scene) else None
        self.electrics = self._new_electrics(want_ports)
        self.policy = ResolvePolicy(scene.skin_distance(), self.electrode_ids, self.resistivity)
        self.timeline = Timeline(scene.modifications)
        self.ledger = EnergyLedger()
        self.stepping = StepPolicy()

    def _new_electrics(self, want_ports: bool) -> ElectricBed:
        return ElectricBed(self.scene, self.timings, log=self.log, want_ports=want_ports,
                           account=self._account_energy, heat_sources=self._sources_fed)

    # --- what the electrics own, as the Simulation's public names ------------------------------
    network = property(lambda self: self.electrics.network)
    system = property(lambda self: self.electrics.system)
    ports = property(lambda self: self.electrics.ports)
    result = property(lambda self: self.electrics.result)
    values = property(lambda self: self.electrics.values)
    solves = property(lambda self: self.electrics.solves)
    superpositions = property(lambda self: self.electrics.superpositions)
    solve_enabled = property(lambda self: self.electrics.solve_enabled)

    # --- set-up --------------------------------------------------------------------------------
    @property
    def scene_hash(self) -> str:
        """sha256 of the scene as it starts (state_file.scene_hash), which saved states carry."""
        if self._scene_hash is None:
            self._scene_hash = scene_hash(self.scene)
        return self._scene_hash

    def electrode_values(self) -> np.ndarray:
        """The scene's electrode values in mesh order: V for voltage meshes, A for current ones."""
        return electrode_values(self.scene)

    @property
    def electrode_ids(self) -> list:
        return list(self.scene.conductivity.meshes)

    def electrode_kind(self, mesh_id) -> str:
        """'voltage' or 'current' (a zero-current electrode is a current electrode at 0 A)."""
        return "voltage" if self.scene.mesh_by_id(mesh_id).kind == "voltage" else "current"

    @property
    def end_time(self) -> float:
        """The scene's duration [s] (0 for a scene without [simulation])."""
        sim = self.scene.simulation
        return float(sim["duration"]) if sim is not None else 0.0

    def initialize(self) -> None:
        """Build what the scene needs (DEM, heat transfer), apply the changes due at t = 0 and solve
        once (if solve_system). Idempotent; after a `solve()` it builds the DEM solve left out."""
        if self.initialized:
            if self.dem is None and not self.scene.is_static:
                self._start_dem()
            return
        self.initialized = True
        if not self.scene.is_static:
            self.dem = dynamics.make_dem(self.scene, self.timeline, self.user_log)
            self.ledger.start_owed(self.dem)
        else:
            self._start_static_heat()
        self._apply_changes(0.0)
        if self.solve_enabled:
            self._rebuild_and_solve()
        self._account_energy()

    def _start_dem(self):
        """The DEM of a moving scene that `solve()` solved without one, on the solved packing."""
        self.dem = dynamics.make_dem(self.scene, self.timeline, self.user_log)
        self.ledger.start_owed(self.dem)
        self._account_energy()  # (the ledger's thermal energy at the start: the DEM's, now)
        if self.result is not None:  # the solve's Joule heat goes to the DEM's heat transfer
            self._set_heat_sources(self.result.particle_heat)
        if self.system is not None:
            self.policy.built(self.dem, self.dem.positions())
            self.policy.fed()
        self._apply_changes(self.time)

    def _start_static_heat(self):
        """Heat transfer of a static bed (None without [enable_heat_transfer]), connected once."""
        self.heat = dynamics.make_static_heat(self.scene)
        if self.heat is not None:
            dynamics.connect_static_heat(self.heat, self.scene, self._contacts()[0])

    # --- contacts and electrics ----------------------------------------------------------------
    def _contacts(self):
        """Current geometric contacts (pairs, walls with electrode mesh indices)."""
        if self.dem is not None:
            return self.dem.contacts()
        p = self.scene.particles
        if self._static_contacts is None:
            self._static_contacts = (scene_pair_contacts(self.scene),
                                     wall_contacts(p.x, p.radius, electrode_trimeshes(self.scene)))
        return self._static_contacts

    def build(self, made=None) -> ContactNetwork:
        """Detect contacts, build the network and assemble its Kirchhoff system (no solve);
        made: (network, sphere resistivities) of the packing now, made already (_network_now)."""
        net, rho_sphere = made if made is not None else self._network_now()
        self.electrics.set_network(net)
        self.policy.built(self.dem, self.dem.positions() if self.dem is not None
                          else np.asarray(self.scene.particles.x, float), rho_sphere)
        return net

    def _network_now(self):
        """(the contact network of the packing now, not made the Simulation's; the spheres'
        resistivities (N,) [Ohm m] it was made with, None without rho(T))."""
        self.scene_hash  # noqa: B018  (taken before update_scene moves the scene's particles)
        self.scene.require_electrodes()
        t = time.perf_counter()
        pairs, walls = self._contacts()
        if self.dem is not None:
            self.dem.update_scene()
        rho, rho_sphere = {}, None
        if self.resistivity is not None:
            T = self.temperatures()
            rho_sphere = self.resistivity.sphere_rho(T)
            self.resistivity.check(T, rho_sphere, self.time)  # no NaN resistivity into a network
            rho = {"rho_sphere": rho_sphere, "rho_mesh": self.resistivity.rho_mesh}
        net = build_network(self.scene, pairs, walls, **rho)
        self.timings["network"] += time.perf_counter() - t
        return net, rho_sphere

    def effective_conductivity(self):
        """The effective conductivity tensor sigma_eff [S/m] of the scene's periodic cell
        (electrics.homogenization) of the packing as it is now."""
        from granucond_fmu.electrics.homogenization import scene_effective_conductivity

        def network():
            pairs, walls = self._contacts()
            if self.dem is not None:
                self.dem.update_scene()
            return build_network(self.scene, pairs, walls)

        return scene_effective_conductivity(self.scene, network)

    def _rebuild_and_solve(self):
        self.build()
        self.electrics.solve_current()

    def _sources_fed(self, qp):
        """A solve feeds the heat: its network is the re-solve policy's reference from now on,
        its Joule heat qp (N,) [W] the heat sources."""
        self.policy.fed()
        self._set_heat_sources(qp)

    def _set_heat_sources(self, qp):
        """Write the Joule heat to the heat transfer (overwritten, not accumulated); zero when
        solve_system is off (the seed: no heat is generated then)."""
        target = self.dem.heat if self.dem is not None else self.heat
        if target is None:
            return
        if self.dem is not None:
            self.ledger.owe(self._now(), target.source)  # the sources so far (they change now)
        n = len(self.scene.particles.radius)
        target.set_sources(np.zeros(n) if (qp is None or not self.solve_enabled) else qp)

    def solve(self, values=None) -> Result | None:
        """Solve the bed now for electrode values (default: the current ones) and return the
        Result (None with solve_system = no). Before `initialize`: the packing at t = 0, no DEM."""
        el = self.electrics
        if values is not None:
            el.values = np.asarray(values, float).copy()
        if not self.initialized:
            self.initialized = True
            if self.scene.is_static:
                self._start_static_heat()
        if self.system is None:
            self.build()
        if not self.solve_enabled:
            el.result = None
            return None
        if self.ports is not None:
            el.superpose()
        else:
            el.solve_current()
        return self.result

    def set_electrode(self, mesh_id, value) -> None:
        """Set the voltage [V] (voltage electrode) or current [A] (current electrode) of a mesh."""
        if mesh_id not in self.electrode_ids:
            raise SceneError(f"{mesh_id!r} is not an electrode of enable_electrical_conductivity",
                             key="mesh", value=mesh_id)
        values = self.values.copy()
        values[self.electrode_ids.index(mesh_id)] = float(value)
        self.set_electrodes(values)

    def set_electrodes(self, values) -> None:
        """Set every electrode value at once, in electrode order (V of voltage electrodes, A of
        current ones); SceneError for a wrong count or a value that is not finite."""
        self.electrics.set_values(self.electrics.check_values(values))

    def set_solve_system(self, on: bool) -> None:
        """The seed's modify_command solve_system yes/no."""
        on = bool(on)
        if on == self.solve_enabled:
            return
        self._account_energy()
        self.electrics.solve_enabled = on
        if on and self.initialized:
            self._rebuild_and_solve()
        elif not on:
            self._set_heat_sources(None)

    def _ensure_ports(self):
        """The port basis of the current network (initialized and built if need be)."""
        if self.ports is None:
            if self.system is None:
                self.initialize()
                if self.system is None:
                    self.build()
            self.electrics.ensure_ports()
        return self.ports

    def port_conductances(self) -> np.ndarray:
        """(k, k) [S]: I = Y V of the electrodes on the current network (dI/dV for a host)."""
        return self._ensure_ports().conductance_matrix()

    def port_outputs(self, values) -> PortOutputs:
        """PortOutputs of electrode values `values` on the current network, from its port
        relation (the state left as it is): equal to the full state's to 1e-13 (ports.py)."""
        if self.ports is None:
            self._ensure_ports()
        return self.electrics.port_outputs(values)

    # the FMU's step policy, simulation/stepping.py: step(t_end, inputs, full, fast) advances and
    # returns what changed (UNCHANGED: nothing), outputs(inputs, full, fast) at the current time;
    # the questions it asks and its idle step are public methods too
    step, outputs, UNCHANGED = stepping.step, stepping.outputs, stepping.UNCHANGED
    ports_suffice, heat_sources_suffice = stepping.ports_suffice, stepping.heat_sources_suffice
    set_port_electrodes, advance_idle = stepping.set_port_electrodes, stepping.advance_idle

    # --- rho(T) --------------------------------------------------------------------------------
    def _follow_resistivity(self, t: float, *, rebuild_due: bool = False) -> np.ndarray:
        """After a heat advance to t [s]: stop on a thermal runaway (SimulationError), else make the
        conductances again when due (and no rebuild is); returns the spheres' rho (N,) [Ohm m]."""
        rc = self.resistivity
        T = self.temperatures()
        rho = rc.sphere_rho(T)
        res = self.result
        try:
            rc.check(T, rho, t, res.electric_resistance if res is not None else None)
        except SimulationError:
            self.time = t  # the run stands where it stopped: the heat (and the DEM) are at t
            raise
        if (not rebuild_due and self.solve_enabled and self.system is not None
                and self.policy.conductances_due(rho)):
            t0 = time.perf_counter()
            # the network that heats (a communication point's may be current): the same
            # conductances are remade whatever the cut
            net = update_resistivity(self.electrics.fed_network, rho, rc.rho_mesh)
            rc.rho_solved = rho
            self.timings["network"] += time.perf_counter() - t0
            self.electrics.set_network(net)
            self.policy.rebased()
            self.electrics.solve_current()
        return rho

    def _advance_static_coupled(self, t_next: float) -> None:
        """Heat of a static bed with rho(T) to t_next [s] in segments of at most the resistivity
        tolerance's worth of change (ResistivityCoupling.segment), each followed up as above."""
        from granucond_fmu.thermal.conduction import heat_rates

        t = self.time
        eps = 1e-12 * max(1.0, abs(t_next))
        rho = self.resistivity.sphere_rho(self.temperatures())  # each segment's end: the next's
        while t < t_next - eps:
            h = self.heat
            dTdt = heat_rates(h.T, h.pi, h.pj, h.H, h.wp, h.wH, h.wT, h.source)[0] / h.C
            dt = min(t_next - t, self.resistivity.segment(h.T, dTdt, rho))
            c = time.perf_counter()
            self.heat.advance(dt)
            self.timings["heat"] += time.perf_counter() - c
            t = t_next if t_next - (t + dt) <= eps else t + dt
            self._inner_time = t  # new conductances' sources take effect at the segment's end
            try:
                rho = self._follow_resistivity(t)
            finally:
                self._inner_time = None

    # --- energy ledger -------------------------------------------------------------------------
    def _now(self) -> float:
        """The Simulation's clock [s]: its time, or inside an advance the end of the chunk of DEM
        steps (or rho(T) heat segment) just taken."""
        t = self._inner_time
        return self.time if t is None else t

    def _thermal(self):  # the heat transfer in effect: the DEM's or the static bed's, or None
        return self.dem.heat if self.dem is not None else self.heat

    def _account_energy(self) -> None:
        """Integrate the power in effect up to now (called before it changes)."""
        self.ledger.account(self._now(), self.electrics.power_now, self.thermal_energy)

    def owed_heat(self) -> float:
        """The Joule heat [J] the particles of a DEM with heat transfer are owed now (paid by
        the next heat step; at most one heat step of the sources); 0 otherwise."""
        h = self.dem.heat if self.dem is not None else None
        return self.ledger.owed_heat(self._now(), h.source if h is not None else None)

    def energy_balance(self) -> dict:
        """The energy ledger since the start [J] on the Simulation's clock: electric (sum V I
        integrated), joule_heat (beta R I^2 integrated), stored (sum C T now minus at the start),
        baths (into the heat-bath meshes) and owed (`owed_heat`). joule_heat = stored + baths +
        owed holds to round-off (ledger.py)."""
        return self.ledger.balance(self._now(), self.electrics.power_now(), self._thermal(),
                                   self.owed_heat())

    # --- time ----------------------------------------------------------------------------------
    def _apply_changes(self, t: float) -> None:
        """The timed changes due at time t [s]."""
        for action, change in self.timeline.due(t):
            if action == "electrode":
                self.set_electrode(*change)
            elif action == "motion":
                self._set_motion(*change)
            else:
                self.set_solve_system(change)

    def _set_motion(self, mesh_id, motion: dict) -> None:  # a timed change of a mesh motion
        if self.dem is None:
            raise SceneError(f"mesh {mesh_id!r} gets a motion, but the bed is static (no "
                             "[simulation], or frozen particles)", key="motion", value=mesh_id)
        self.dem.set_motion(mesh_id, dynamics.mesh_motion(motion))

    def advance(self, t_end: float, *, on_step=None, stop=None) -> bool:
        """Advance to time t_end [s] (DEM steps, re-solves, heat, timed changes); True at t_end.
        The DEM steps on its own grid, dem.time = dem.steps * dt: an advance takes the whole
        steps up to t_end and carries the remainder, so the steps taken do not depend on how time
        is cut into advances. on_step(sim) is called after each chunk (progress); stop() is asked
        after each chunk: True ends the advance at a consistent point (self.time = dem.time) and
        returns False. The Joule heat follows the Simulation's clock exactly (ledger.py)."""
        self.initialize()
        eps = 1e-12 * max(1.0, abs(t_end))
        while self.time < t_end - eps:
            t_next = max(min(self.timeline.next_event(t_end), t_end), self.time)
            if self.dem is not None:
                try:
                    if not self._advance_dem(t_next, on_step, stop):
                        return False
                finally:
                    self._inner_time = None
            else:
                self._advance_static(t_next)
            self.time = t_next
            self._apply_changes(self.time)
            if on_step is not None:
                on_step(self)
            if stop is not None and self.time < t_end - eps and stop():
                return False
        return True

    def _advance_static(self, t_next):
        if self.heat is not None and t_next > self.time:
            if self.resistivity is not None and self.system is not None and self.solve_enabled:
                self._advance_static_coupled(t_next)
                return
            t = time.perf_counter()
            self.heat.advance(t_next - self.time)
            self.timings["heat"] += time.perf_counter() - t

    def _advance_dem(self, t_next, on_step, stop) -> bool:
        """DEM steps up to the last grid point <= t_next [s], in chunks ending on absolute
        multiples of CHUNK steps (there only, the re-solve triggers: _grid_check) or at t_next,
        a communication point: there the packing's network is solved, reported and not fed,
        whenever the DEM has stepped since the last build. False when stop() ended it."""
        dem = self.dem
        n_target = int(math.floor(t_next / dem.dt + 1e-6))
        while dem.steps < n_target:
            n = min(n_target, (dem.steps // CHUNK + 1) * CHUNK) - dem.steps
            t = time.perf_counter()
            if dem.heat is None:
                dem.step(n)
            else:
                self.ledger.step_with_heat(dem, n)
            self.timings["dem"] += time.perf_counter() - t
            last = dem.steps >= n_target
            # the time a grid re-solve's sources take effect: the grid time dem.time, however
            # far past it the communication point t_next lies
            self._inner_time = dem.time
            made = self._grid_check() if dem.steps % CHUNK == 0 else None
            el = self.electrics
            if last and el.solve_enabled and self.policy.steps_built != dem.steps:
                first = el.system is None or el.fed_network is None  # nothing heats yet: feed
                self._inner_time = t_next  # (where a first solve takes effect)
                self.build(made)  # the packing of the communication point, reported
                el.solve_current(feed=first)
            if not last:
                self.time = dem.time
                if on_step is not None:
                    on_step(self)
                if stop is not None and stop():
                    return False
        return True

    def _grid_check(self):
        """At a multiple of CHUNK DEM steps: the triggers of resolve.py against the network that
        heats; a due one is built and solved (fed); else the packing's network made (or None)."""
        dem, el, pol = self.dem, self.electrics, self.policy
        ref = el.fed_network
        due = el.solve_enabled and (el.system is None or ref is None or pol.network_due(dem))
        made = None
        if el.solve_enabled and not due and pol.steps_solved != dem.steps:
            made = self._network_now()  # the overlaps may have deepened
            due = pol.drifted(ref, made[0], self.scene.conductivity.conductance_tolerance)
        if self.resistivity is not None:
            self._follow_resistivity(dem.time, rebuild_due=due)
        if due:
            self.build(made)
            el.solve_current()
            return None
        return made

    # --- probes --------------------------------------------------------------------------------
    def temperatures(self) -> np.ndarray | None:
        if self.dem is not None and self.dem.heat is not None:
            return self.dem.temperatures()
        return self.heat.T.copy() if self.heat is not None else None

    def temperature_stats(self) -> tuple[float, float]:
        """(mean, max) particle temperature [K]; NaN without heat transfer or particles."""
        if self.dem is None and self.heat is not None:
            return self.heat.temperature_stats()  # one kernel pass, no copy (every FMU step)
        T = self.temperatures()
        if T is None or not len(T):
            return math.nan, math.nan
        return float(T.mean()), float(T.max())

    def thermal_energy(self) -> float | None:
        h = self._thermal()
        return h.thermal_energy() if h is not None else None

    def mesh_values(self):
        """(voltages [V], currents [A]) of the electrodes now."""
        return self.electrics.mesh_values()

    def probe_values(self) -> dict:
        """The probes.csv row now (probe_row.probe_row: its columns and units)."""
        return probe_row(self)

    def snapshot(self):
        """The bed now as plain arrays for the frame writers (snapshot.snapshot)."""
        return snapshot(self)

    # --- state ---------------------------------------------------------------------------------
    def parts(self) -> dict:
        """The parts whose state a saved state holds, by name (saved_state composes them)."""
        return {"electrics": self.electrics, "policy": self.policy, "timeline": self.timeline,
                "ledger": self.ledger}

    def get_state(self, extra: dict | None = None) -> bytes:
        """Everything needed to continue bit for bit, as a data-only state file (saved_state.py);
        extra: plain JSON values stored with it (a run's schedule, an FMU's variables)."""
        return saved_state.dumps(self, extra)

    def set_state(self, blob: bytes, *, source: str = "state") -> dict:
        """Restore a state of get_state of this scene and return the extra values stored with
        it; `resumed` is True from then on. Nothing is solved. A state that cannot be restored
        raises StateError naming `source` and leaves this Simulation as it was."""
        restored, extra = saved_state.loads(self, blob, source)
        self.scene.particles.x = restored.pop("scene_x")
        self.time = restored["time"]
        self.initialized = restored["initialized"]
        self.timings.clear()
        self.timings.update(restored["timings"])
        self.dem, self.heat = restored["dem"], restored["heat"]
        if self.resistivity is not None:
            self.resistivity = restored["resistivity"]
            restored["policy"].resistivity = self.resistivity
        self.electrics, self.policy = restored["electrics"], restored["policy"]
        self.timeline, self.ledger = restored["timeline"], restored["ledger"]
        self._static_contacts = None
        self.stepping = StepPolicy()
        self.resumed = True
        return extra

    def restored_parts(self):
        """Fresh parts of this Simulation's scene, for saved_state to fill."""
        return {"electrics": self._new_electrics(self.electrics.want_ports),
                "policy": ResolvePolicy(self.scene.skin_distance(), self.electrode_ids, None),
                "timeline": Timeline(self.scene.modifications), "ledger": EnergyLedger(),
                "resistivity": ResistivityCoupling(self.scene) if self.resistivity is not None
                else None}
