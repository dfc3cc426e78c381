"""`Simulation`: the one object that the CLI, the FMU and the validation suite drive.

It owns the scene's state, the DEM (when something moves), heat transfer (when asked for) and the
electrics, and advances them in time. It models only what the scene needs:

* no [simulation] table, or frozen particles: a static bed — no DEM steps; electrics once, heat
  transfer (if on) advanced with its own stable step;
* no enable_electric_heating: no heating arrays; solve_system = no: no solve and no heat;
* the network is solved again only when needed: a particle has moved more than `skin_distance` since
  the last solve, the DEM has rebuilt its neighbour list (as the seed does), a contact has opened or
  closed (a lid loading a bed forms its contacts within microns, long before anything moves by a
  skin distance), or `solve_system` has switched on. A change of electrode values on an unchanged network is not a solve: the potentials
  are linear in the electrode values, so the port basis (k unit solves, ports.py) gives the new
  state by superposition.

Public API (what the CLI, the FMU and the validation suite use):
    sim = Simulation(scene); sim.initialize()
    sim.advance(t_end)                 # to time t_end [s]
    sim.set_electrode(mesh_id, value)  # V of a voltage electrode, A of a current electrode
    sim.set_electrodes(values)         # all of them at once (electrode order)
    sim.probe_values()                 # dict of the probes.csv columns
    sim.temperature_stats()            # (mean, max) particle temperature [K]
    sim.port_conductances()            # (k, k) dI/dV [S] of the electrodes
    sim.port_outputs(values)           # electrode V, I, power, resistance for other values, O(k^2)
    sim.ports_suffice()                # True: electrode changes need nothing but port_outputs
    sim.get_state() / sim.set_state(blob)   # everything, as a data-only .npz (io/state_file.py)
    sim.resumed                        # True once a state has been restored
    sim.solve()                        # static: solve now and return a Result
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from granucond_fmu.electrics import heating, probes
from granucond_fmu.geometry.contacts import wall_contacts
from granucond_fmu.network.scene_contacts import scene_pair_contacts
from granucond_fmu.electrics.system import ElectricState, ElectricSystem
from granucond_fmu.errors import SceneError, SimulationError
from granucond_fmu.io.state_file import scene_hash
from granucond_fmu.network.build import (ContactNetwork, build_network, electrode_trimeshes,
                                         update_resistivity)
from granucond_fmu.network.resistivity import ResistivityCoupling


CHUNK = 50  # DEM steps between the re-solve checks (on multiples of it: see _advance_dem)


class PortOutputs(NamedTuple):
    """The electrodes for given electrode values u on an unchanged network (electrode order)."""

    outputs: list  # y = H u: current [A] of each voltage electrode, voltage [V] of each current one
    voltages: list  # mesh voltages [V]
    currents: list  # mesh currents [A], from the mesh into the bed
    power: float  # sum_m V_m I_m [W]: the power fed into the bed (= sum R I^2, Tellegen)
    resistance: float  # (V_a - V_b) / I_a [Ohm] of a two-electrode bed, NaN otherwise


@dataclass
class Result:
    """A solved bed: the network, its electric state, heat [W] and timings [s]."""

    network: ContactNetwork
    state: ElectricState
    pair_heat: np.ndarray | None
    wall_heat: np.ndarray | None
    particle_heat: np.ndarray | None
    particle_potential: np.ndarray
    joule_power: float  # power fed in by the electrodes, sum V I [W] (= sum R I^2, electrode_power)
    heating_power: float | None  # Joule heat written to the particles, sum beta R I^2 [W]
    electric_resistance: float | None
    probes: dict
    timings: dict


def electrode_power(state: ElectricState) -> float:
    """The power [W] the electrodes feed into the bed, sum_m V_m I_m over the electrodes with a
    voltage (a floating electrode carries no current), with the state's electrode currents: the
    definition `PortRelation.port_values` uses too, so the FMU's fast path and probes.csv report
    one number. Equal to the contacts' sum G dV^2 (Tellegen) where that has its digits; at extreme
    contrast the rounding-level drops of huge contacts swamp the contact sum, not this one."""
    power = 0.0
    for v, i in zip(state.mesh_voltage.tolist(), state.mesh_current.tolist()):
        if v == v:
            power += v * i
    return power


class Simulation:
    """A scene and everything its advance has produced (see the module docstring)."""

    def __init__(self, scene, *, log=None, want_ports: bool = False):
        self.scene = scene
        self._scene_hash = None  # of the scene as it starts: see scene_hash
        self.log = log if (log is not None and scene.conductivity.verbose) else None
        self.user_log = log
        self.want_ports = want_ports  # keep the port basis up to date (an FMU needs dI/dV)
        self.network: ContactNetwork | None = None
        self.system: ElectricSystem | None = None
        self.result: Result | None = None
        self.timings: dict = {"network": 0.0, "assembly": 0.0, "solver_setup": 0.0,
                              "solve": 0.0, "dem": 0.0, "heat": 0.0}
        self.time = 0.0
        self.values = self.electrode_values()
        self.solve_enabled = bool(scene.conductivity.solve_system)
        self.solves = 0
        self.superpositions = 0
        self.dem = None
        self.heat = None
        self.ports = None
        self.resumed = False  # True once a state of get_state() has been restored
        self._x_solved = None  # particle centres at the last network build [m]
        self._builds_solved = -1
        self._signature_solved = None  # DEM contact signature at the last network build
        self._warm = None  # node potentials of the last solve on the new network (warm start)
        self._static_contacts = None  # (pairs, walls) of a static bed, found once
        self._mod_next = 0
        self._pending_motions: list = []  # (start time, mesh id, motion dict)
        self._initialized = False
        # set_port_electrodes set the values and the heat sources but not yet the per-contact
        # state (result): made when read (_catch_up) or by the next _finish
        self._state_behind = False
        # rho(T) (network/resistivity.py): None when every resistivity is constant
        self.resistivity = ResistivityCoupling(scene) if ResistivityCoupling.active(scene) else None
        # energy ledger: electric energy [J] fed in up to the clock [s], the Simulation's (the
        # host's) clock: _now()
        self._electric_energy = 0.0
        self._joule_heat = 0.0
        self._energy_clock = 0.0
        self._thermal_energy_start = None
        # the Joule heat owed to the particles of a DEM with heat transfer (_owe): per particle
        # [J], the sources in effect integrated from the end of the last heat step to
        # _owed_clock [s] on the Simulation's clock; paid into the next heat step (_pay_owed)
        self._owed = None
        self._owed_clock = 0.0
        self._inner_time = None  # inside an advance: the Simulation's time at a chunk's end [s]

    # --- set-up --------------------------------------------------------------------------------
    @property
    def scene_hash(self) -> str:
        """sha256 of the scene (state_file.scene_hash) that a saved state of it carries, taken
        when first asked for and at the latest at the first network build, before anything
        moves (changes made to the scene before, such as an FMU's parameters, are in it)."""
        if self._scene_hash is None:
            self._scene_hash = scene_hash(self.scene)
        return self._scene_hash

    def electrode_values(self) -> np.ndarray:
        """Electrode values in mesh order: V for voltage meshes, A for current ones (0: zero-current)."""
        return np.array([m.voltage if m.kind == "voltage" else (m.current or 0.0)
                         for m in self.scene.electrodes()], float)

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
        the network once (if solve_system). Idempotent. After a `solve()` of a moving scene it
        builds the DEM that solve left out, on the solved packing (`_start_dem`)."""
        if self._initialized:
            if self.dem is None and not self.scene.is_static:
                self._start_dem()
            return
        self._initialized = True
        sc = self.scene
        if not sc.is_static:
            self.dem = self._make_dem()
            self._start_owed()
        else:
            self._start_static_heat()
        self._apply_modifications(0.0)
        if self.solve_enabled:
            self._rebuild_and_solve()
        self._account_energy()

    def _start_dem(self):
        """The DEM of a moving scene whose t = 0 packing `solve()` has solved without one: built
        on that packing (nothing has moved), the changes due at t = 0 applied, the re-solve
        triggers referred to the solved network (a DEM contact change from then on re-solves)."""
        self.dem = self._make_dem()
        self._start_owed()
        self._account_energy()  # (the ledger's thermal energy at the start: the DEM's, now)
        if self.result is not None:  # the solve's Joule heat goes to the DEM's heat transfer
            self._set_heat_sources(self.result.particle_heat)
        if self.system is not None:
            self._x_solved = self.dem.positions()
            self._builds_solved = self.dem.n_builds
            self._signature_solved = self._contact_signature()
        self._apply_modifications(self.time)

    def _start_static_heat(self):
        """Heat transfer of a static bed (None without [enable_heat_transfer]) with its contacts,
        found once: the pairs, and the wall contacts of every heat-bath mesh, an electrode or not
        (a heated die wall exchanges heat as the electrodes do)."""
        self.heat = self._make_static_heat()
        if self.heat is None:
            return
        from granucond_fmu.geometry.mesh_contacts import TriMesh

        p = self.scene.particles
        baths = self.heat.bath_ids
        walls = wall_contacts(p.x, p.radius, [TriMesh(np.asarray(
            self.scene.mesh_by_id(m).triangles, float)) for m in baths])
        self.heat.set_contacts(self._contacts()[0], walls, mesh_ids=baths)

    def _make_static_heat(self):
        """Heat transfer of a bed that does not move, or None without [enable_heat_transfer]."""
        if self.scene.heat_transfer is None:
            return None
        from granucond_fmu.thermal.conduction import HeatTransfer

        return HeatTransfer(self.scene, self._heat_settings())

    def _heat_settings(self):
        from granucond_fmu.thermal.conduction import HeatSettings

        ht = self.scene.heat_transfer
        c = self.scene.conductivity
        return HeatSettings(initial_temperature=ht["initial_temperature"],
                            mesh_temperature={m.id: m.temperature for m in self.scene.meshes
                                              if m.temperature is not None},
                            contact_area=c.contact_area, area_correction=c.use_heat_conduction_area,
                            interval=ht["interval"])

    def _make_dem(self, pending: list | None = None):
        """A DEM of the scene as it starts, of its [simulation] engine (engine.DEM, or
        lammps_engine.LammpsDEM for engine = "lammps"); the motions that start later go to
        `pending` (default: the Simulation's list of pending motions)."""
        from granucond_fmu.dem.engine import DEM, DEMSettings

        pending = self._pending_motions if pending is None else pending

        s = self.scene.simulation
        settings = DEMSettings(dt=s["timestep"], dt_fraction=s["timestep_fraction"],
                               gravity=tuple(s["gravity"]), skin=s["skin"],
                               periodic=tuple(s["periodic"]),
                               box_lo=tuple(s["box_lo"]) if s["box_lo"] else None,
                               box_hi=tuple(s["box_hi"]) if s["box_hi"] else None,
                               tsuji=s["tsuji"])
        motions = {}
        for m in self.scene.meshes:
            if m.motion is None:
                continue
            if m.motion["start"] > 0.0:
                pending.append((m.motion["start"], m.id, m.motion))
            else:
                motions[m.id] = _motion(m.motion)
        heat = self._heat_settings() if self.scene.heat_transfer is not None else None
        if s.get("engine", "granucond") == "lammps":
            from granucond_fmu.dem.lammps_engine import LammpsDEM

            DEM = LammpsDEM  # the same interface (dem/lammps_engine.py)
        if self.user_log is None:
            return DEM(self.scene, settings, motions=motions, heat=heat)
        # a user's log gets the DEM's warnings (a time step above the stable limit) as one line
        # each, not as Python warnings with a source line
        import warnings

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            dem = DEM(self.scene, settings, motions=motions, heat=heat)
        for w in caught:
            self.user_log(f"granucond: warning: {w.message}")
        return dem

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

    def build(self) -> ContactNetwork:
        """Detect contacts, build the network and assemble its Kirchhoff system (no solve)."""
        self.scene_hash  # noqa: B018  (taken before update_scene moves the scene's particles)
        self.scene.require_electrodes()
        t = time.perf_counter()
        pairs, walls = self._contacts()
        if self.dem is not None:
            self.dem.update_scene()
        rho = {}
        if self.resistivity is not None:
            T = self.temperatures()
            rho_sphere = self.resistivity.sphere_rho(T)
            self.resistivity.check(T, rho_sphere, self.time)  # no NaN resistivity into a network
            rho = {"rho_sphere": rho_sphere, "rho_mesh": self.resistivity.rho_mesh}
            self.resistivity.rho_solved = rho_sphere
        self.network = build_network(self.scene, pairs, walls, **rho)
        self.timings["network"] += time.perf_counter() - t
        old = self.system
        self.system = self._electric_system(self.network)
        self.ports = None
        self._x_solved = (self.dem.positions() if self.dem is not None
                          else np.asarray(self.scene.particles.x, float))
        self._builds_solved = self.dem.n_builds if self.dem is not None else 0
        self._signature_solved = self._contact_signature() if self.dem is not None else None
        self._warm = self._warm_start(old)
        return self.network

    def effective_conductivity(self):
        """The effective conductivity tensor of the scene's periodic cell, sigma_eff [S/m]
        (electrics.homogenization: three unit-field solves with periodic fluctuations) of the
        packing as it is now; needs a box periodic along x, y and z, no electrode meshes."""
        from granucond_fmu.electrics.homogenization import effective_conductivity

        cell = self.scene.periodic_cell()
        if cell is None or not np.all(cell[2]):
            got = ("no periodic box" if cell is None else
                   "periodic = [" + ", ".join(str(bool(v)).lower() for v in cell[2]) + "]")
            raise SceneError(f"the effective conductivity needs a periodic cell, got {got}: "
                             "periodic = [true, true, true] with box_lo and box_hi ([particles] "
                             "of a static packing, [simulation] of a moving one)", key="periodic",
                             value=None if cell is None else cell[2].tolist(),
                             file=self.scene.file)
        pairs, walls = self._contacts()
        if self.dem is not None:
            self.dem.update_scene()
        net = build_network(self.scene, pairs, walls)
        c = self.scene.conductivity
        return effective_conductivity(net, cell[0], cell[1], solver=c.solver,
                                      tol=c.hypre_convergence_tolerance,
                                      maxiter=c.hypre_max_iterations)

    def _warm_start(self, old):
        """Node potentials of the previous solve, as a warm start on the new network."""
        if old is None or self.result is None:
            return None
        pot = self.result.particle_potential
        net = self.network
        N, M = net.n_nodes, net.n_meshes
        full = np.zeros(N + M)
        ok = net.node_of_particle >= 0
        full[net.node_of_particle[ok]] = np.nan_to_num(pot[ok])
        full[N:] = np.nan_to_num(self.result.state.mesh_voltage)
        return full

    def _rebuild_and_solve(self):
        self.build()
        self._solve_current(self._warm)

    def _ensure_ports(self):
        """The port basis of the current network (k unit solves, counted and timed), kept until
        the network is rebuilt."""
        if self.ports is None:
            from granucond_fmu.electrics.ports import port_relation

            t = time.perf_counter()
            self.ports = port_relation(self.system)
            self.solves += len(self.values)
            self.timings["solve"] += time.perf_counter() - t
        return self.ports

    def _solve_current(self, x0=None):
        if self.want_ports:
            state = self._ensure_ports().state(self.values)
        else:
            t = time.perf_counter()
            state = self.system.solve(self.values, x0=x0)
            self.solves += 1
            self.timings["solve"] += time.perf_counter() - t
        self._finish(state)

    def _finish(self, state: ElectricState):
        """Result, heating and heat sources of a new electric state."""
        self._account_energy()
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
        self.timings["solver_setup"] = state.setup_seconds
        self.result = Result(network=net, state=state, pair_heat=pair_heat, wall_heat=wall_heat,
                             particle_heat=qp, particle_potential=pot,
                             joule_power=electrode_power(state), heating_power=heat,
                             electric_resistance=probes.bed_resistance(state),
                             probes=probes.evaluate(self.scene.calculate, state),
                             timings=dict(self.timings))
        self._state_behind = False
        self._set_heat_sources(qp)

    def _set_heat_sources(self, qp):
        """Write the Joule heat to the heat transfer (overwritten, not accumulated); zero when
        solve_system is off (the seed: no heat is generated then)."""
        target = self.dem.heat if self.dem is not None else self.heat
        if target is None:
            return
        if self.dem is not None:
            self._owe(self._now())  # the sources in effect so far (they change now)
        n = len(self.scene.particles.radius)
        target.set_sources(np.zeros(n) if (qp is None or not self.solve_enabled) else qp)

    def solve(self, values=None) -> Result | None:
        """Solve the bed now for electrode values (default: the current ones) and return the
        Result; with solve_system = no the network is built and None returned. Before
        `initialize`, the packing as it is (t = 0) is solved: a static bed gets its heat transfer,
        a moving scene no DEM yet (a one-off solve needs none); a later `advance` builds the DEM
        on this packing and moves it (`initialize`)."""
        if values is not None:
            self.values = np.asarray(values, float).copy()
        if not self._initialized:
            self._initialized = True
            if self.scene.is_static:
                self._start_static_heat()
        if self.system is None:
            self.build()
        if not self.solve_enabled:
            self.result = None
            return None
        if self.ports is not None:
            self._finish(self.ports.state(self.values))
            self.superpositions += 1
        else:
            self._solve_current(self._warm)
        return self.result

    def set_electrode(self, mesh_id, value) -> None:
        """Set the voltage [V] (voltage electrode) or current [A] (current electrode) of a mesh.
        On an unchanged network the new state follows by superposition, not by a solve."""
        k = self.electrode_ids.index(mesh_id) if mesh_id in self.electrode_ids else None
        if k is None:
            raise SceneError(f"{mesh_id!r} is not an electrode of enable_electrical_conductivity",
                             key="mesh", value=mesh_id)
        values = self.values.copy()
        values[k] = float(value)
        self.set_electrodes(values)

    def set_electrodes(self, values) -> None:
        """Set every electrode value at once, in electrode order (V of voltage electrodes, A of
        current ones); one superposition on an unchanged network, no solve."""
        u = np.asarray(values, float)
        if u.shape != self.values.shape:
            raise SceneError(f"{u.size} electrode values for the {len(self.values)} electrodes "
                             f"{', '.join(self.electrode_ids)}: give one value each",
                             key="values", value=u.tolist())
        for mid, x in zip(self.electrode_ids, u.tolist()):
            if not math.isfinite(x):
                raise SceneError(f"electrode {mid!r}: value {x!r} is not finite", key="value",
                                 value=x)
        if np.array_equal(u, self.values) and not self._state_behind:
            return
        self.values = u.copy()
        if self.system is None or not self.solve_enabled:
            return
        self._finish(self._ensure_ports().state(self.values))
        self.superpositions += 1

    def set_solve_system(self, on: bool) -> None:
        """The seed's modify_command solve_system yes/no."""
        on = bool(on)
        if on == self.solve_enabled:
            return
        self._account_energy()
        self.solve_enabled = on
        if on and self._initialized:
            self._rebuild_and_solve()
        elif not on:
            self._set_heat_sources(None)

    def _ensure_system(self):
        """The Kirchhoff system of the current network (initialized and built if need be)."""
        if self.system is None:
            self.initialize()
            if self.system is None:
                self.build()
        return self.system

    def port_conductances(self) -> np.ndarray:
        """(k, k) [S]: I = Y V of the electrodes on the current network (dI/dV for a host)."""
        self._ensure_system()
        return self._ensure_ports().conductance_matrix()

    def port_outputs(self, values) -> PortOutputs:
        """The electrodes for electrode values `values` (a sequence of floats in electrode order:
        V of voltage, A of current electrodes) on the current network, from its port relation,
        leaving the state as it is: y = H u, the mesh voltages [V] and currents [A], the power
        sum V I [W] (`PortRelation.port_values`) and the two-electrode resistance [Ohm]
        (`probes.resistance`: inf when no current flows, NaN for another number of electrodes).
        The same electrode currents, power and resistance as `probe_values()` of the full state
        at these values to 1e-13 relative (ports.py; tested at 1e12 conductance contrast)."""
        ports = self.ports
        if ports is None:
            self._ensure_system()
            ports = self._ensure_ports()
        y, v, i, power = ports.port_values(values)
        r = probes.resistance(v[0], v[1], i[0]) if len(v) == 2 else math.nan
        # tuple.__new__: the NamedTuple without its Python-level __new__ (this runs every FMU step)
        return tuple.__new__(PortOutputs, (y, v, i, power, r))

    def heat_sources_suffice(self) -> bool:
        """True when a change of electrode values needs, besides the port outputs, only new Joule
        heat sources: a solved static bed with heat transfer whose port basis is built
        (`set_port_electrodes` gives both from the port relation)."""
        return (self.ports is not None and self.solve_enabled and self.dem is None
                and self.heat is not None)

    def set_port_electrodes(self, values) -> PortOutputs:
        """`set_electrodes(values)` at the cost of the port relation where heat_sources_suffice():
        the values are set, the heat transfer gets their Joule heat from the port relation's
        quadratic form (PortRelation.joule_form, the superposition's particle heat to 1e-12), and
        `port_outputs(values)` is returned; the per-contact state (result) is made when it is
        read (mesh_values, probe_values, get_state) or by the next set_electrodes. Elsewhere:
        set_electrodes, then port_outputs."""
        u = [float(x) for x in values]
        if not (self.heat_sources_suffice() and len(u) == len(self.values)
                and all(map(math.isfinite, u))):
            self.set_electrodes(u)  # and its errors
            return self.port_outputs(u)
        self._account_energy()  # the power in effect so far (it changes now)
        self.values = np.array(u)
        self._state_behind = True
        heat = self.heat.source
        if self.scene.conductivity.enable_electric_heating:
            form = self.ports.joule_form(len(heat))
            form.sources(u, out=heat)
            total = form.total(u)
        else:
            heat[:] = 0.0
            total = 0.0
        po = self.port_outputs(u)
        self._port_power = (po.power, total)  # for the energy ledger (_power_now)
        return po

    def _catch_up(self) -> None:
        """The per-contact state of the values that set_port_electrodes set."""
        if self._state_behind and self.ports is not None and self.solve_enabled:
            self._finish(self.ports.state(self.values))
            self.superpositions += 1

    def advance_idle(self, t_end: float) -> bool:
        """`advance(t_end)` at the cost of a few comparisons where nothing can happen before
        t_end (an FMU stepping an unchanged network): ports_suffice() (a solved static bed
        without heat transfer, its port basis built) and no timed change pending. Then only the
        clock moves, as advance would move it, and True is returned; otherwise nothing is done
        and False is returned (call advance)."""
        # ports_suffice() spelled out: this runs every FMU step, one method call is 5 % of it
        if (self.ports is None or not self.solve_enabled or self.dem is not None
                or self.heat is not None or self._pending_motions
                or self._mod_next < len(self.scene.modifications) or not self.scene.is_static):
            return False
        a = t_end if t_end >= 0.0 else -t_end  # advance's tolerance, 1e-12 max(1, |t_end|)
        if self.time < t_end - 1e-12 * (a if a > 1.0 else 1.0):  # noqa: FURB136 (no call)
            self.time = t_end
        return True

    def ports_suffice(self) -> bool:
        """True when a change of electrode values changes nothing but what `port_outputs` gives:
        a solved static bed without heat transfer whose port basis is built (no heat source and
        no DEM follows the contact currents, so their superposition may wait for
        set_electrodes)."""
        return (self.ports is not None and self.solve_enabled and self.dem is None
                and self.heat is None)

    def _needs_solve(self) -> bool:
        if not self.solve_enabled:
            return False
        if self.system is None:
            return True
        if self.dem is None:
            return False
        if self.dem.n_builds != self._builds_solved:
            return True
        if self._contact_signature() != self._signature_solved:
            # a contact opened or closed: the network changed even if nothing moved by a skin
            # distance (a lid loading a bed forms its contacts within microns)
            return True
        moved = self.dem.positions() - self._x_solved
        return float(np.sqrt((moved * moved).sum(axis=1)).max(initial=0.0)) > \
            self.scene.skin_distance()

    def _contact_signature(self):
        """The DEM's contact set that the network is built from, now, as a tuple of three plain
        ints (touching pairs, touching sphere-triangle contacts of the electrodes, a hash of the
        set: DEM.contact_signature): it changes when one contact opens while another closes,
        which counts miss, and not for a contact with a mesh that is no electrode (a die wall)."""
        return self.dem.contact_signature(self.electrode_ids)

    # --- temperature-dependent resistivity (network/resistivity.py) ----------------------------
    def _electric_system(self, net: ContactNetwork) -> ElectricSystem:
        c = self.scene.conductivity
        kinds = [self.electrode_kind(m) for m in self.electrode_ids]
        system = ElectricSystem(net, kinds, solver=c.solver, tol=c.hypre_convergence_tolerance,
                                maxiter=c.hypre_max_iterations, log=self.log,
                                full_output=c.hypre_full_output)
        self.timings["assembly"] += system.assembly_seconds
        return system

    def _follow_resistivity(self, t: float, *, rebuild_due: bool = False) -> np.ndarray:
        """After a heat advance to time t [s]: stop on a thermal runaway (SimulationError), then,
        unless a rebuild is due anyway, re-solve when a conducting sphere's rho has moved more
        than resistivity_tolerance since the network's conductances were made. Returns the
        spheres' rho (N,) [Ohm m] at t."""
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
                and rc.change(rho) > rc.tolerance):
            self._resolve_resistivity(rho)
        return rho

    def _resolve_resistivity(self, rho_sphere) -> None:
        """Solve the network again at the spheres' resistivities rho_sphere (N,) [Ohm m]: the same
        contacts, G = 1/(rho_c s + f) (no contact search), and a new Kirchhoff system and port
        relation: new objects, so that whatever is cached on the old ones is not reused."""
        t = time.perf_counter()
        old = self.system
        self.network = update_resistivity(self.network, rho_sphere, self.resistivity.rho_mesh)
        self.resistivity.rho_solved = rho_sphere
        self.timings["network"] += time.perf_counter() - t
        self.system = self._electric_system(self.network)
        self.ports = None
        self._warm = self._warm_start(old)
        self._solve_current(self._warm)

    def _advance_static_coupled(self, t_next: float) -> None:
        """Heat of a static bed with rho(T) to t_next [s] in segments of at most the
        resistivity tolerance's worth of change (ResistivityCoupling.segment), each followed by
        the runaway check and, when due, a re-solve."""
        from granucond_fmu.thermal.conduction import heat_rates

        rc = self.resistivity
        t = self.time
        eps = 1e-12 * max(1.0, abs(t_next))
        rho = rc.sphere_rho(self.temperatures())  # then each segment's end gives the next's
        while t < t_next - eps:
            h = self.heat
            dTdt = heat_rates(h.T, h.pi, h.pj, h.H, h.wp, h.wH, h.wT, h.source)[0] / h.C
            dt = min(t_next - t, rc.segment(h.T, dTdt, rho))
            c = time.perf_counter()
            self.heat.advance(dt)
            self.timings["heat"] += time.perf_counter() - c
            t = t_next if t_next - (t + dt) <= eps else t + dt
            self._inner_time = t  # a re-solve's sources take effect at the segment's end
            try:
                rho = self._follow_resistivity(t)
            finally:
                self._inner_time = None

    # --- energy ledger -------------------------------------------------------------------------
    def _now(self) -> float:
        """The Simulation's clock [s]: its time, or inside an advance the time that the chunk
        of DEM steps (or the rho(T) heat segment of a static bed) just taken ends at (a re-solve
        there changes the sources at that time)."""
        t = self._inner_time
        return self.time if t is None else t

    def _start_owed(self) -> None:
        """Nothing owed, from the DEM's time on (a DEM with heat transfer; else no ledger)."""
        dem = self.dem
        self._owed = np.zeros(len(dem.heat.source)) if dem.heat is not None else None
        self._owed_clock = float(dem.time)

    def _owe(self, t: float) -> None:
        """Add the heat sources in effect [W], integrated from _owed_clock to t [s], to the owed
        heat (called before the sources change: set_electrodes, re-solves, solve_system off)."""
        if self._owed is None:
            return
        d = t - self._owed_clock
        if d != 0.0:
            self._owed += self.dem.heat.source * d
            self._owed_clock = t

    def _pay_owed(self, m: int) -> None:
        """m DEM steps, the last of which ends a heat step (of K = interval * dt): that heat step
        runs with the source (owed + q (t_b - owed_clock)) / K, t_b its end and q the sources in
        effect, so that the heat put in up to t_b is the integral of the sources over the
        Simulation's clock; then the owed is zero at t_b."""
        dem = self.dem
        heat = dem.heat
        q = heat.source.copy()
        t_b = (dem.steps + m) * dem.dt  # the DEM's grid time after the m steps (dem.time)
        K = heat.settings.interval * dem.dt
        heat.source[:] = (self._owed + q * (t_b - self._owed_clock)) / K
        try:
            dem.step(m)
        finally:
            heat.source[:] = q
        self._owed[:] = 0.0
        self._owed_clock = float(dem.time)

    def _owing(self) -> bool:
        """True when the next heat step must pay owed heat: the owed clock is not at the start
        of the heat step that the DEM's steps are in (a window, a re-solve or the end of an
        advance fell inside it)."""
        dem = self.dem
        k = dem.heat.settings.interval
        return self._owed_clock != (dem.steps - dem.steps % k) * dem.dt or bool(
            self._owed.any())

    def owed_heat(self) -> float:
        """The Joule heat [J] the particles are owed now: the sources in effect since the end
        of the last heat step of a DEM, integrated on the Simulation's clock (paid by the next
        heat step; at most one heat step of the sources); 0 without DEM heat transfer."""
        if self._owed is None:
            return 0.0
        q = self.dem.heat.source
        return float(self._owed.sum() + q.sum() * (self._now() - self._owed_clock))

    def _power_now(self) -> tuple[float, float]:
        """(sum V I [W] fed in by the electrodes, Joule heat sources [W]) in effect now."""
        res = self.result
        if res is None or not self.solve_enabled:
            return 0.0, 0.0
        if self._state_behind:  # set_port_electrodes' values: the port power, the form's heat
            return self._port_power
        return float(res.joule_power), float(res.heating_power or 0.0)

    def _account_energy(self) -> None:
        """Integrate the power in effect up to now (called before it changes)."""
        clock = self._now()  # the ledger's clock: the host's, not the heat's own
        if self._thermal_energy_start is None:
            self._thermal_energy_start = self.thermal_energy()
        dt = clock - self._energy_clock
        if dt > 0.0:
            P, Q = self._power_now()
            self._electric_energy += P * dt
            self._joule_heat += Q * dt
        self._energy_clock = clock

    def energy_balance(self) -> dict:
        """The energy ledger since the start [J], on the Simulation's clock (the host's: the
        sources are piecewise constant between set_electrodes calls and re-solves, and are
        integrated over exactly those windows): electric (sum V I integrated over time),
        joule_heat (the Joule heat sources integrated, beta R I^2: equal to electric for beta = 1),
        stored (thermal energy sum C T now minus at the start), baths (heat into the heat-bath
        meshes) and owed (`owed_heat`: the heat of the current partial heat step of a DEM, not
        yet in the particles; 0 for a static bed, whose heat advances by the exact durations).
        joule_heat = stored + baths + owed holds to round-off: the heat steps are explicit, so
        the stored energy changes by dt (sources - bath flows) each step, and a DEM's heat step
        after a window boundary carries the owed heat (_pay_owed)."""
        clock = self._now()
        P, Q = self._power_now()
        dt = max(clock - self._energy_clock, 0.0)
        h = self.dem.heat if self.dem is not None else self.heat
        e0 = self._thermal_energy_start
        return {"electric": self._electric_energy + P * dt, "joule_heat": self._joule_heat + Q * dt,
                "stored": (h.thermal_energy() - e0) if (h is not None and e0 is not None)
                else 0.0,
                "baths": float(h.heat_to_baths) if h is not None else 0.0,
                "owed": self.owed_heat()}

    # --- time ----------------------------------------------------------------------------------
    def _apply_modifications(self, t: float) -> None:
        mods = self.scene.modifications
        while self._mod_next < len(mods) and mods[self._mod_next]["time"] <= t + 1e-15:
            m = mods[self._mod_next]
            self._mod_next += 1
            if m.get("voltage") is not None:
                self.set_electrode(m["mesh"], m["voltage"])
            if m.get("current") is not None:
                self.set_electrode(m["mesh"], m["current"])
            if m.get("motion") is not None:
                self._set_motion(m["mesh"], m["motion"])
            if m.get("solve_system") is not None:
                self.set_solve_system(m["solve_system"])
        while self._pending_motions and self._pending_motions[0][0] <= t + 1e-15:
            _, mid, motion = self._pending_motions.pop(0)
            self._set_motion(mid, motion)

    def _set_motion(self, mesh_id, motion: dict) -> None:
        if self.dem is None:
            raise SceneError(f"mesh {mesh_id!r} gets a motion, but the bed is static (no "
                             "[simulation], or frozen particles)", key="motion", value=mesh_id)
        self.dem.set_motion(mesh_id, _motion(motion))

    def _next_event(self, t_end):
        times = [t_end]
        mods = self.scene.modifications
        if self._mod_next < len(mods):
            times.append(mods[self._mod_next]["time"])
        if self._pending_motions:
            times.append(self._pending_motions[0][0])
        return min(times)

    def advance(self, t_end: float, *, on_step=None, stop=None) -> bool:
        """Advance to time t_end [s]: DEM steps (if anything moves), re-solves when triggered,
        heat transfer, timed changes; returns True when t_end is reached.

        The DEM steps on its own grid, dem.time = dem.steps * dt: an advance takes the whole
        steps up to t_end and carries the remainder (self.time = t_end, the DEM at the last grid
        point <= t_end), so the clock and the steps agree for any step size, and the steps taken
        do not depend on how the time is cut into advances. on_step(sim) is called after each
        chunk of steps (progress); stop(), when given, is asked after each chunk: True ends the
        advance there, at a consistent point (whole steps, re-solve checks made; self.time =
        dem.time), and advance returns False.

        Joule heat on the host's clock: the heat sources are piecewise constant on the
        Simulation's clock, changing at set_electrodes and at re-solves (these at the time the
        chunk of DEM steps ends: dem.time, or t_end after the last chunk), and the heat put into
        the particles is their integral over exactly those windows, not whole DEM steps of the
        latest sources. With a DEM the heat steps run on its grid, so the sources in effect since
        the last heat step are owed (a vector [J] per particle, _owe, called before the sources
        change) and paid by the next heat step, which runs with the one-step source
        (owed + q (t_b - t_owed)) / K (_pay_owed). At every heat step boundary the heat put in is
        exact to rounding; between them only the current partial step's heat is owed
        (energy_balance's "owed"). A static bed's heat advances by the exact durations."""
        self.initialize()
        eps = 1e-12 * max(1.0, abs(t_end))
        while self.time < t_end - eps:
            t_next = max(min(self._next_event(t_end), t_end), self.time)
            if self.dem is not None:
                if not self._advance_dem(t_next, on_step, stop):
                    return False
            else:
                self._advance_static(t_next)
            self.time = t_next
            self._apply_modifications(self.time)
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
        """DEM steps up to the last grid point <= t_next [s] (a micro-step of tolerance for the
        rounding of t_next), in chunks ending on absolute multiples of CHUNK steps or at t_next,
        each followed by the re-solve checks; False when stop() ended it after a chunk."""
        try:
            return self._advance_dem_steps(t_next, on_step, stop)
        finally:
            self._inner_time = None

    def _advance_dem_steps(self, t_next, on_step, stop) -> bool:
        dem = self.dem
        n_target = int(math.floor(t_next / dem.dt + 1e-6))
        while dem.steps < n_target:
            # the displacement check runs every chunk (the DEM's list check every step): often
            # enough that no particle overshoots the skin distance by much; on absolute step
            # multiples, so that the checks (and the solves) fall on the same steps however the
            # run is cut into advances (an interrupted and continued run, an FMU's small steps)
            n = min(n_target, (dem.steps // CHUNK + 1) * CHUNK) - dem.steps
            t = time.perf_counter()
            if dem.heat is None:
                dem.step(n)
            else:
                self._step_heat(n)
            self.timings["dem"] += time.perf_counter() - t
            # the Simulation's time at this chunk's end, when a re-solve's sources take effect:
            # dem.time, or t_next after the last chunk (the host's communication point, whose
            # outputs are those of the DEM's state at its last grid point)
            self._inner_time = dem.time if dem.steps < n_target else t_next
            due = self._needs_solve()
            if self.resistivity is not None:
                self._follow_resistivity(dem.time, rebuild_due=due)
            if due:
                self._rebuild_and_solve()
            if dem.steps < n_target:
                self.time = dem.time
                if on_step is not None:
                    on_step(self)
                if stop is not None and stop():
                    return False
        return True

    def _step_heat(self, n: int) -> None:
        """n DEM steps with heat transfer, the first heat step among them paying the owed heat
        (_pay_owed) when a window boundary fell inside it; the owed clock then follows the heat
        steps (each of the sources in effect, nothing owed)."""
        dem = self.dem
        k = dem.heat.settings.interval
        m = k - dem.steps % k  # steps to the end of the current heat step
        owing = self._owing()
        if m <= n and owing:
            self._pay_owed(m)
            n -= m
            owing = False
            if n == 0:
                return
        dem.step(n)
        if not owing:
            self._owed_clock = (dem.steps - dem.steps % k) * dem.dt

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
        h = self.dem.heat if self.dem is not None else self.heat
        return h.thermal_energy() if h is not None else None

    def mesh_values(self):
        """(voltages [V], currents [A]) of the electrodes now."""
        self._catch_up()
        if self.result is None:
            nan = np.full(len(self.values), np.nan)
            v = np.where([self.electrode_kind(m) == "voltage" for m in self.electrode_ids],
                         self.values, nan)
            i = np.where(np.isnan(v), self.values, nan)
            if not self.solve_enabled:
                return v, np.where(np.isnan(v), self.values, 0.0)
            return v, i
        st = self.result.state
        return st.mesh_voltage.copy(), st.mesh_current.copy()

    def probe_values(self) -> dict:
        """The probes.csv row: time, <mesh>.voltage/current (electrodes), <mesh>.fx/fy/fz/z (all
        meshes), electric_resistance [Ohm], joule_power [W], temperature_mean/max [K], solves."""
        self._catch_up()
        row = {"time": self.time}
        v, i = self.mesh_values()
        for k, mid in enumerate(self.electrode_ids):
            row[f"{mid}.voltage"] = float(v[k])
            row[f"{mid}.current"] = float(i[k])
        for m in self.scene.meshes:
            if self.dem is not None:
                f = self.dem.mesh_force(m.id)
                z = float(self.dem.mesh_position(m.id)[2])
            else:
                f = np.full(3, np.nan)
                z = float(np.asarray(m.triangles)[:, :, 2].mean())
            row[f"{m.id}.fx"], row[f"{m.id}.fy"], row[f"{m.id}.fz"] = (float(a) for a in f)
            row[f"{m.id}.z"] = z
        res = self.result
        row["electric_resistance"] = (float(res.electric_resistance)
                                      if res is not None and res.electric_resistance is not None
                                      else math.nan)
        row["joule_power"] = float(res.joule_power) if res is not None else 0.0
        row["temperature_mean"], row["temperature_max"] = self.temperature_stats()
        row["solves"] = self.solves
        row["residual"] = float(res.state.residual) if res is not None else math.nan
        return row

    # --- state ---------------------------------------------------------------------------------
    def get_state(self, extra: dict | None = None) -> bytes:
        """Everything needed to continue bit for bit, as a data-only state file (io/state_file.py:
        an .npz of arrays plus a JSON header carrying the scene's hash): time, the DEM's arrays,
        temperatures, electrode values, counters, pending timed changes, the re-solve bookkeeping,
        the network with its electric state, the port basis and the warm start. extra: plain
        JSON values stored with it (a run's schedule, an FMU's variables)."""
        from granucond_fmu.io import state_file

        self._catch_up()
        arrays: dict = {}
        plain = {"time": float(self.time), "values": [float(v) for v in self.values],
                 "solve_enabled": bool(self.solve_enabled), "solves": int(self.solves),
                 "superpositions": int(self.superpositions), "mod_next": int(self._mod_next),
                 "pending_motions": state_file.plain([list(m) for m in self._pending_motions]),
                 "initialized": bool(self._initialized), "timings": state_file.plain(self.timings),
                 "builds_solved": int(self._builds_solved),
                 "signature_solved": state_file.plain(self._signature_solved),
                 "n_particles": int(len(self.scene.particles.radius))}
        plain["energy"] = {"electric": float(self._electric_energy),
                           "joule_heat": float(self._joule_heat),
                           "clock": float(self._energy_clock),
                           "thermal_start": state_file.plain(self._thermal_energy_start),
                           "owed_clock": float(self._owed_clock)}
        if self._owed is not None:
            arrays["energy/owed"] = self._owed
        arrays["scene_x"] = np.asarray(self.scene.particles.x, float)
        if self.resistivity is not None and self.resistivity.rho_solved is not None:
            arrays["rho_solved"] = np.asarray(self.resistivity.rho_solved, float)
        for name, a in (("x_solved", self._x_solved), ("warm", self._warm)):
            if a is not None:
                arrays[name] = np.asarray(a)
        if self.dem is not None:
            plain["dem"], dem_arrays = self.dem.export_state()
            arrays.update({f"dem/{k}": a for k, a in dem_arrays.items()})
        heat = self.dem.heat if self.dem is not None else self.heat
        if heat is not None:
            plain["heat"], heat_arrays = heat.export_state()
            arrays.update({f"heat/{k}": a for k, a in heat_arrays.items()})
        if self.network is not None:
            plain["network"] = _put_dataclass("net/", self.network, arrays)
        if self.system is not None:
            plain["system"] = {"has_solution": self.system.solution is not None}
            if self.system.solution is not None:
                arrays["system/x"] = self.system.solution
        res = self.result
        if res is not None:
            d = {k: state_file.plain(getattr(res, k)) for k in _RESULT_PLAIN}
            if res.network is not self.network:  # built anew (build()) but not solved yet
                d["network"] = _put_dataclass("rnet/", res.network, arrays)
            d["state"] = _put_dataclass("state/", res.state, arrays)
            for k in _RESULT_ARRAYS:
                if getattr(res, k) is not None:
                    arrays[f"result/{k}"] = getattr(res, k)
            plain["result"] = d
        if self.ports is not None:
            p = self.ports
            arrays["ports/X"], arrays["ports/H"] = p.X, p.H
            plain["ports"] = [_put_dataclass(f"ports/{k}/", st, arrays)
                              for k, st in enumerate(p.basis_states)]
        header = {"scene": self.scene_hash, "sim": plain, "extra": state_file.plain(extra or {})}
        return state_file.dumps(header, arrays)

    def set_state(self, blob: bytes, *, source: str = "state") -> dict:
        """Restore a state of get_state of this scene (its hash must match) and return the extra
        values stored with it; `resumed` is True from then on. Nothing is solved: the network,
        its system, the electric state and the port basis are rebuilt from the arrays. A state
        that cannot be restored (another scene, another version, corrupt, truncated, missing
        entries, wrong shapes or dtypes) raises StateError naming `source` (the file) and leaves
        this Simulation as it was."""
        from granucond_fmu.io import state_file

        header, arrays = state_file.loads(blob, source)
        if header.get("scene") != self.scene_hash:
            raise state_file.StateError(
                f"{source}: saved from another scene (scene hash {str(header.get('scene'))[:12]}"
                f"..., this scene's is {self.scene_hash[:12]}...): continue it with the scene it "
                "was written by (only duration and the output intervals may change)")
        rd = state_file.Reader(arrays, source)
        sim = header.get("sim")
        if not isinstance(sim, dict):
            rd.fail("header has no 'sim' table")
        try:
            new = self._state_from(sim, rd)
        except state_file.StateError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as e:
            # an inconsistent state that passed the entry checks: refused, never half applied
            rd.fail(f"inconsistent content ({type(e).__name__}: {e})")
        self.scene.particles.x = new.pop("_scene_x")
        for k, v in new.items():
            setattr(self, k, v)
        self._static_contacts = None
        self._state_behind = False  # the restored result is that of the restored values
        self.resumed = True
        extra = header.get("extra", {})
        return state_file.from_plain(extra) if isinstance(extra, dict) else {}

    def _state_from(self, d: dict, rd) -> dict:
        """The attributes a state restores, built from its header `d` and arrays (checked by the
        Reader `rd`), without touching this Simulation's own (they are set when all is read)."""
        from granucond_fmu.io import state_file

        v = rd.value
        n = len(self.scene.particles.radius)
        if v(d, "n_particles", int, "sim") != n:
            rd.fail(f"{d['n_particles']} particles, the scene has {n}")
        values = np.array(v(d, "values", list, "sim"), float)
        if values.shape != self.values.shape:
            rd.fail(f"{values.size} electrode values, the scene has {self.values.size} electrodes")
        out = {"time": v(d, "time", float, "sim"), "values": values,
               "solve_enabled": v(d, "solve_enabled", bool, "sim"),
               "solves": v(d, "solves", int, "sim"),
               "superpositions": v(d, "superpositions", int, "sim"),
               "_mod_next": v(d, "mod_next", int, "sim"),
               "_pending_motions": [(float(t), str(m), dict(mo)) for t, m, mo in
                                    state_file.from_plain(v(d, "pending_motions", list, "sim"))],
               "_initialized": v(d, "initialized", bool, "sim"),
               "timings": {str(a): float(b) for a, b in v(d, "timings", dict, "sim").items()},
               "_builds_solved": v(d, "builds_solved", int, "sim"),
               "_signature_solved": state_file.from_plain(d.get("signature_solved")),
               "_scene_x": rd.array("scene_x", "f", shape=(n, 3), dtype=float)}
        if not 0 <= out["_mod_next"] <= len(self.scene.modifications):
            rd.fail(f"modification index {out['_mod_next']} out of range")
        out["_x_solved"] = (rd.array("x_solved", "f", shape=(n, 3), dtype=float)
                            if rd.has("x_solved") else None)
        out["_warm"] = rd.array("warm", "f", ndim=1, dtype=float) if rd.has("warm") else None
        if "energy" in d:  # the energy ledger (absent in a state of an older GranuCond: zero)
            e = v(d, "energy", dict, "sim")
            out["_electric_energy"] = v(e, "electric", float, "energy")
            out["_joule_heat"] = v(e, "joule_heat", float, "energy")
            out["_energy_clock"] = v(e, "clock", float, "energy")
            ts = e.get("thermal_start")
            if ts is not None and not isinstance(ts, (int, float)):
                rd.fail("energy thermal_start is not a number")
            out["_thermal_energy_start"] = None if ts is None else float(ts)
        if self.resistivity is not None:
            rc = ResistivityCoupling(self.scene)
            if rd.has("rho_solved"):
                rc.rho_solved = rd.array("rho_solved", "f", shape=(n,), dtype=float)
            out["resistivity"] = rc
        # the DEM and the heat transfer: fresh objects built from the scene, their arrays then
        # replaced (a failed restore leaves this Simulation's own untouched)
        dem = heat = None
        if "dem" in d:
            if self.scene.is_static:
                rd.fail("holds a DEM, but the scene is static")
            dem = self._make_dem(pending=[])
            dem.import_state(v(d, "dem", dict, "sim"), rd.sub("dem/"))
            heat = dem.heat
        elif not self.scene.is_static:
            if out["time"] > 0.0:
                # (at t = 0 a moving scene may have been solved without its DEM: solve())
                rd.fail(f"holds no DEM at t = {out['time']!r} s, but the scene moves")
        elif out["_initialized"]:
            heat = self._make_static_heat()
        if ("heat" in d) != (heat is not None):
            rd.fail("heat transfer state and scene disagree ([enable_heat_transfer])")
        if "heat" in d:
            heat.import_state(v(d, "heat", dict, "sim"), rd.sub("heat/"))
        out["dem"] = dem
        out["heat"] = heat if dem is None else None
        # the owed Joule heat of a DEM with heat transfer (absent in an older state: nothing
        # owed from the DEM's last heat step on, as that GranuCond's heat steps assumed)
        out["_owed"], out["_owed_clock"] = None, 0.0
        if dem is not None and dem.heat is not None:
            k = dem.heat.settings.interval
            out["_owed"] = (rd.array("energy/owed", "f", shape=(n,), dtype=float).copy()
                            if rd.has("energy/owed") else np.zeros(n))
            e = d.get("energy")
            oc = e.get("owed_clock") if isinstance(e, dict) else None
            if oc is not None and not isinstance(oc, (int, float)):
                rd.fail("energy owed_clock is not a number")
            out["_owed_clock"] = (float(oc) if oc is not None
                                  else (dem.steps - dem.steps % k) * dem.dt)
        # the network, its Kirchhoff system, the electric result and the port basis
        net = system = result = ports = None
        if "network" in d:
            net = _get_network(v(d, "network", dict, "sim"), rd, n, len(self.electrode_ids))
            net.x = out["_scene_x"] if net.x is None else net.x
            c = self.scene.conductivity
            kinds = [self.electrode_kind(m) for m in self.electrode_ids]
            system = ElectricSystem(net, kinds, solver=c.solver, tol=c.hypre_convergence_tolerance,
                                    maxiter=c.hypre_max_iterations, log=self.log,
                                    full_output=c.hypre_full_output)
            sd = v(d, "system", dict, "sim")
            if v(sd, "has_solution", bool, "system"):
                system.set_solution(rd.array("system/x", "f", shape=(system.n_unknowns,),
                                             dtype=float))
        if "result" in d:
            if net is None:
                rd.fail("holds an electric result without its network")
            rdict = v(d, "result", dict, "sim")
            rnet = net
            if "network" in rdict:  # the result's network is not the current one
                rnet = _get_network(v(rdict, "network", dict, "result"), rd.sub("r"), n,
                                    len(self.electrode_ids))
                rnet.x = out["_scene_x"] if rnet.x is None else rnet.x
            net_of_result, net = net, rnet
            state = _get_state(v(rdict, "state", dict, "result"), rd, "state/", net)
            kw = {k: (rd.array(f"result/{k}", "f", shape=(n,) if k in ("particle_heat",
                                                                     "particle_potential")
                               else (len(net.G) if k == "pair_heat" else len(net.wG),),
                               dtype=float) if rd.has(f"result/{k}") else None)
                  for k in _RESULT_ARRAYS}
            if kw["particle_potential"] is None:
                rd.fail("missing entry 'result/particle_potential'")
            kw.update({k: state_file.from_plain(rdict.get(k)) for k in _RESULT_PLAIN})
            result = Result(network=net, state=state, **kw)
            net = net_of_result
        if "ports" in d:
            if system is None:
                rd.fail("holds a port basis without its network")
            k = net.n_meshes
            X = rd.array("ports/X", "f", shape=(system.n_unknowns, k), dtype=float)
            H = rd.array("ports/H", "f", shape=(k, k), dtype=float)
            states = [_get_state(s, rd, f"ports/{j}/", net)
                      for j, s in enumerate(v(d, "ports", list, "sim"))]
            from granucond_fmu.electrics.ports import PortRelation

            ports = PortRelation(system, X, H, states)
        out.update(network=net, system=system, result=result, ports=ports)
        return out


def _motion(m: dict):
    """dem.walls.MeshMotion of the checked keys of a [mesh.motion] table."""
    from granucond_fmu.dem.walls import MeshMotion

    return MeshMotion(kind=m["kind"], velocity=tuple(m["velocity"]),
                      direction=tuple(m["direction"]), amplitude=m["amplitude"],
                      frequency=m["frequency"], phase=m["phase"], target_force=m["target_force"],
                      target_pressure=m["target_pressure"], area=m["area"],
                      max_velocity=m["max_velocity"], gain=m["gain"], axis=tuple(m["axis"]),
                      angular_velocity=m["angular_velocity"],
                      center=None if m["center"] is None else tuple(m["center"]))


# --- the saved state's pieces (get_state / set_state) -------------------------------------------
_RESULT_PLAIN = ("joule_power", "heating_power", "electric_resistance", "probes", "timings")
_RESULT_ARRAYS = ("pair_heat", "wall_heat", "particle_heat", "particle_potential")


def _put_dataclass(prefix: str, obj, arrays: dict) -> dict:
    """The fields of a dataclass: arrays into `arrays` under prefix + name, the rest as plain
    values (returned, with the list of array fields)."""
    import dataclasses

    from granucond_fmu.io.state_file import plain

    meta, names = {}, []
    for f in dataclasses.fields(obj):
        a = getattr(obj, f.name)
        if isinstance(a, np.ndarray):
            arrays[prefix + f.name] = a
            names.append(f.name)
        else:
            meta[f.name] = plain(a)
    meta["arrays"] = names
    return meta


def _get_network(meta: dict, rd, n: int, k: int) -> ContactNetwork:
    """The ContactNetwork of a saved state (n particles, k electrodes), its index arrays checked
    to lie in range (they reach compiled kernels)."""
    sub = rd.sub("net/")
    N = rd.value(meta, "n_nodes", int, "network")
    mesh_ids = rd.value(meta, "mesh_ids", list, "network")
    if len(mesh_ids) != k:
        rd.fail(f"the network has {len(mesh_ids)} electrodes, the scene {k}")
    have = set(rd.value(meta, "arrays", list, "network"))
    pi = sub.index("pi", n)
    kp = len(pi)
    wp = sub.index("wp", n)
    kw = len(wp)

    def opt(name, shape):
        return sub.array(name, "f", shape=shape) if name in have else None

    return ContactNetwork(
        n_nodes=N, node_of_particle=sub.index("node_of_particle", N, lo=-1, length=n),
        node_pos=sub.array("node_pos", "f", shape=(N, 3)), mesh_ids=[str(m) for m in mesh_ids],
        pi=pi, pj=sub.index("pj", n, length=kp), ni=sub.index("ni", N, length=kp),
        nj=sub.index("nj", N, length=kp), G=sub.array("G", "f", shape=(kp,)),
        beta=opt("beta", (kp,)), _pos=opt("_pos", (kp, 3)), wp=wp,
        wn=sub.index("wn", N, length=kw), wm=sub.index("wm", k, length=kw),
        wG=sub.array("wG", "f", shape=(kw,)), wbeta=opt("wbeta", (kw,)),
        wpos=sub.array("wpos", "f", shape=(kw, 3)), pd=opt("pd", (kp,)), x=opt("x", (n, 3)),
        r=opt("r", (n,)), pshift=opt("pshift", (kp, 3)), s=opt("s", (kp,)), f=opt("f", (kp,)),
        ws=opt("ws", (kw,)), wf=opt("wf", (kw,)))


def _get_state(meta: dict, rd, prefix: str, net: ContactNetwork) -> ElectricState:
    """The ElectricState of a saved state on network `net` (shapes checked against it)."""
    from granucond_fmu.io.state_file import from_plain

    sub = rd.sub(prefix)
    M = net.n_meshes
    shapes = {"potential": (net.n_nodes,), "mesh_voltage": (M,), "mesh_current": (M,),
              "mesh_current_kirchhoff": (M,), "current": (len(net.G),),
              "wall_current": (len(net.wG),)}
    kw = {name: sub.array(name, "fi", shape=shape) for name, shape in shapes.items()}
    where = prefix.rstrip("/")
    for name, types in (("mesh_ids", list), ("method", str), ("iterations", int),
                        ("converged", bool), ("residual", float), ("error_estimate", float),
                        ("power_balance", float), ("current_balance", float),
                        ("joule_power_unit", float), ("span", float), ("n_unknowns", int),
                        ("floating_nodes", int), ("floating_clusters", int),
                        ("setup_seconds", float), ("solve_seconds", float), ("history", list)):
        kw[name] = from_plain(rd.value(meta, name, types, where))
    return ElectricState(**kw)
