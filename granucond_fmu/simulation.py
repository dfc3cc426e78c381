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
    sim.get_state() / sim.set_state(blob)   # everything, the electrical state included
    sim.resumed                        # True once a state has been restored
    sim.solve()                        # static: solve now and return a Result
"""

from __future__ import annotations

import math
import pickle
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from granucond_fmu.electrics import heating, probes
from granucond_fmu.geometry.contacts import pair_contacts, wall_contacts
from granucond_fmu.electrics.system import ElectricState, ElectricSystem
from granucond_fmu.errors import SceneError
from granucond_fmu.network.build import ContactNetwork, build_network, electrode_trimeshes

STATE_VERSION = 1  # of get_state(); the FMU's saved state carries it too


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
    joule_power: float  # electric power dissipated in the contacts, sum R I^2 [W]
    heating_power: float | None  # Joule heat written to the particles, sum beta R I^2 [W]
    electric_resistance: float | None
    probes: dict
    timings: dict


class Simulation:
    """A scene and everything its advance has produced (see the module docstring)."""

    def __init__(self, scene, *, log=None, want_ports: bool = False):
        self.scene = scene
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
        self._signature_solved = None  # DEM contact counts at the last network build
        self._warm = None  # node potentials of the last solve on the new network (warm start)
        self._static_contacts = None  # (pairs, walls) of a static bed, found once
        self._mod_next = 0
        self._pending_motions: list = []  # (start time, mesh id, motion dict)
        self._initialized = False

    # --- set-up --------------------------------------------------------------------------------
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
        the network once (if solve_system). Idempotent."""
        if self._initialized:
            return
        self._initialized = True
        sc = self.scene
        if not sc.is_static:
            self.dem = self._make_dem()
        else:
            self.heat = self._make_static_heat()
        self._apply_modifications(0.0)
        if self.solve_enabled:
            self._rebuild_and_solve()
        elif self.heat is not None:
            self.heat.set_contacts(*self._contacts())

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

    def _make_dem(self):
        from granucond_fmu.dem.engine import DEM, DEMSettings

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
                self._pending_motions.append((m.motion["start"], m.id, m.motion))
            else:
                motions[m.id] = _motion(m.motion)
        heat = self._heat_settings() if self.scene.heat_transfer is not None else None
        dem = DEM(self.scene, settings, motions=motions, heat=heat)
        if self.user_log is not None and settings.dt is not None and settings.dt > dem.dt_limit:
            self.user_log(f"warning: timestep {settings.dt:g} s exceeds the stable limit "
                          f"{dem.dt_limit:g} s")
        return dem

    # --- contacts and electrics ----------------------------------------------------------------
    def _contacts(self):
        """Current geometric contacts (pairs, walls with electrode mesh indices)."""
        if self.dem is not None:
            return self.dem.contacts()
        p = self.scene.particles
        if self._static_contacts is None:
            self._static_contacts = (pair_contacts(p.x, p.radius),
                                     wall_contacts(p.x, p.radius, electrode_trimeshes(self.scene)))
        return self._static_contacts

    def build(self) -> ContactNetwork:
        """Detect contacts, build the network and assemble its Kirchhoff system (no solve)."""
        t = time.perf_counter()
        pairs, walls = self._contacts()
        if self.dem is not None:
            self.dem.update_scene()
        self.network = build_network(self.scene, pairs, walls)
        self.timings["network"] += time.perf_counter() - t
        c = self.scene.conductivity
        kinds = [self.electrode_kind(m) for m in self.electrode_ids]
        old = self.system
        self.system = ElectricSystem(self.network, kinds, solver=c.solver,
                                     tol=c.hypre_convergence_tolerance,
                                     maxiter=c.hypre_max_iterations, log=self.log,
                                     full_output=c.hypre_full_output)
        self.timings["assembly"] += self.system.assembly_seconds
        self.ports = None
        self._x_solved = (self.dem.positions() if self.dem is not None
                          else np.asarray(self.scene.particles.x, float))
        self._builds_solved = self.dem.n_builds if self.dem is not None else 0
        self._signature_solved = self._contact_signature() if self.dem is not None else None
        self._warm = self._warm_start(old)
        return self.network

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
                             joule_power=state.joule_power_unit, heating_power=heat,
                             electric_resistance=probes.bed_resistance(state),
                             probes=probes.evaluate(self.scene.calculate, state),
                             timings=dict(self.timings))
        self._set_heat_sources(qp)

    def _set_heat_sources(self, qp):
        """Write the Joule heat to the heat transfer (overwritten, not accumulated); zero when
        solve_system is off (the seed: no heat is generated then)."""
        target = self.dem.heat if self.dem is not None else self.heat
        if target is None:
            return
        n = len(self.scene.particles.radius)
        target.set_sources(np.zeros(n) if (qp is None or not self.solve_enabled) else qp)

    def solve(self, values=None) -> Result | None:
        """Solve the bed now for electrode values (default: the current ones) and return the
        Result; with solve_system = no the network is built and None returned."""
        if values is not None:
            self.values = np.asarray(values, float).copy()
        if not self._initialized:
            self._initialized = True
            if self.scene.is_static:
                self.heat = self._make_static_heat()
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
        if np.array_equal(u, self.values):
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
        (`probes.resistance`: inf when no current flows, NaN for another number of electrodes)."""
        ports = self.ports
        if ports is None:
            self._ensure_system()
            ports = self._ensure_ports()
        y, v, i, power = ports.port_values(values)
        r = probes.resistance(v[0], v[1], i[0]) if len(v) == 2 else math.nan
        # tuple.__new__: the NamedTuple without its Python-level __new__ (this runs every FMU step)
        return tuple.__new__(PortOutputs, (y, v, i, power, r))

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
        """(touching sphere pairs, touching sphere-triangle contacts) of the DEM now."""
        return self.dem.contact_counts()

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

    def advance(self, t_end: float, *, on_step=None) -> None:
        """Advance to time t_end [s]: DEM steps (if anything moves), re-solves when triggered,
        heat transfer, timed changes. on_step(sim) is called after each chunk (progress)."""
        self.initialize()
        eps = 1e-12 * max(1.0, abs(t_end))
        while self.time < t_end - eps:
            t_next = max(min(self._next_event(t_end), t_end), self.time)
            if self.dem is not None:
                self._advance_dem(t_next, on_step)
            else:
                self._advance_static(t_next)
            self.time = t_next if self.dem is None else self.dem.time
            if self.time >= t_next - eps:
                self._apply_modifications(self.time)
            if on_step is not None:
                on_step(self)

    def _advance_static(self, t_next):
        if self.heat is not None and t_next > self.time:
            t = time.perf_counter()
            self.heat.advance(t_next - self.time)
            self.timings["heat"] += time.perf_counter() - t

    def _advance_dem(self, t_next, on_step):
        dem = self.dem
        n_total = int(round((t_next - dem.time) / dem.dt))
        if n_total <= 0:
            dem.time = max(dem.time, t_next)
            return
        # check the re-solve triggers often enough that no particle overshoots the skin distance
        # by much: the DEM's own list check runs every step, the displacement check every chunk
        chunk = max(1, min(n_total, 50))
        done = 0
        while done < n_total:
            n = min(chunk, n_total - done)
            t = time.perf_counter()
            dem.step(n)
            self.timings["dem"] += time.perf_counter() - t
            done += n
            if self._needs_solve():
                self._rebuild_and_solve()
            if on_step is not None and done < n_total:
                self.time = dem.time
                on_step(self)

    # --- probes --------------------------------------------------------------------------------
    def temperatures(self) -> np.ndarray | None:
        if self.dem is not None and self.dem.heat is not None:
            return self.dem.temperatures()
        return self.heat.T.copy() if self.heat is not None else None

    def temperature_stats(self) -> tuple[float, float]:
        """(mean, max) particle temperature [K]; NaN without heat transfer or particles."""
        T = self.temperatures()
        if T is None or not len(T):
            return math.nan, math.nan
        return float(T.mean()), float(T.max())

    def thermal_energy(self) -> float | None:
        h = self.dem.heat if self.dem is not None else self.heat
        return h.thermal_energy() if h is not None else None

    def mesh_values(self):
        """(voltages [V], currents [A]) of the electrodes now."""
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
    def get_state(self) -> bytes:
        """Everything needed to continue exactly: time, DEM, heat, electrode values, the network
        and the electric state, counters and pending timed changes (pickled)."""
        d = {k: getattr(self, k) for k in (
            "time", "values", "solve_enabled", "solves", "superpositions", "dem", "heat",
            "network", "result", "_x_solved", "_builds_solved", "_mod_next", "_pending_motions",
            "_initialized", "timings")}
        d["system"] = self.system
        d["ports"] = self.ports
        d["scene_x"] = np.asarray(self.scene.particles.x).copy()
        d["version"] = STATE_VERSION
        return pickle.dumps(d, protocol=pickle.HIGHEST_PROTOCOL)

    def set_state(self, blob: bytes) -> None:
        """Restore a state of get_state (of this scene); `resumed` is True from then on."""
        d = pickle.loads(blob)
        if d.get("version") != STATE_VERSION:
            raise SceneError(f"state version {d.get('version')} is not {STATE_VERSION}",
                             key="state", value=d.get("version"))
        for k, v in d.items():
            if k in ("version", "scene_x"):
                continue
            setattr(self, k, v)
        self.scene.particles.x = d["scene_x"]
        if self.dem is not None:
            self.dem.scene = self.scene
        if self.system is not None:
            self.system.log = self.log
        self._warm = None
        self._static_contacts = None
        self.resumed = True


def _motion(m: dict):
    """dem.walls.MeshMotion of the checked keys of a [mesh.motion] table."""
    from granucond_fmu.dem.walls import MeshMotion

    return MeshMotion(kind=m["kind"], velocity=tuple(m["velocity"]),
                      direction=tuple(m["direction"]), amplitude=m["amplitude"],
                      frequency=m["frequency"], phase=m["phase"], target_force=m["target_force"],
                      target_pressure=m["target_pressure"], area=m["area"],
                      max_velocity=m["max_velocity"], gain=m["gain"])
