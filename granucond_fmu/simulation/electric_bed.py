"""The electrics of the bed: the contact network, its Kirchhoff system, the port relation, the
electrode values and the electric state they give, with the Joule heat.

`ElectricBed` owns that state. A new network (`set_network`) gets a new Kirchhoff system and drops
the port basis; a change of electrode values on an unchanged network is a superposition of the
port basis (k unit solves, electrics/ports.py), not a solve. The potentials of the last solve are
the warm start of the next network's. The Simulation tells it when the network changed; it tells
the Simulation, through two callbacks, when the power in effect is about to change (`account`: the
energy ledger integrates up to now) and when the Joule heat sources are new (`heat_sources`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from granucond_fmu.electrics import heating, probes
from granucond_fmu.electrics.ports import PortRelation, port_relation
from granucond_fmu.electrics.system import ElectricState, ElectricSystem
from granucond_fmu.errors import SceneError
from granucond_fmu.io.state_file import from_plain, plain
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.scene.schema import MAGNITUDE_MAX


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


RESULT_PLAIN = ("joule_power", "heating_power", "electric_resistance", "probes", "timings")
RESULT_ARRAYS = ("pair_heat", "wall_heat", "particle_heat", "particle_potential")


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


def electrode_values(scene) -> np.ndarray:
    """Electrode values in mesh order: V for voltage meshes, A for current ones (0: zero-current)."""
    return np.array([m.voltage if m.kind == "voltage" else (m.current or 0.0)
                     for m in scene.electrodes()], float)


class ElectricBed:
    """Network, system, port basis, electrode values and electric result of a scene (see the
    module docstring). timings: the Simulation's dict of seconds, which this adds to."""

    def __init__(self, scene, timings: dict, *, log=None, want_ports: bool = False,
                 account=None, heat_sources=None):
        self.scene = scene
        self.timings = timings
        self.log = log
        self.want_ports = want_ports  # keep the port basis up to date (an FMU needs dI/dV)
        self.account = account or (lambda: None)
        self.heat_sources = heat_sources or (lambda qp: None)
        self.electrode_ids = list(scene.conductivity.meshes)
        self.kinds = ["voltage" if scene.mesh_by_id(m).kind == "voltage" else "current"
                      for m in self.electrode_ids]
        self.values = electrode_values(scene)
        self.solve_enabled = bool(scene.conductivity.solve_system)
        self.network: ContactNetwork | None = None
        self.system: ElectricSystem | None = None
        self.ports: PortRelation | None = None
        self.result: Result | None = None
        self.warm = None  # node potentials of the last solve on the new network (warm start)
        self.solves = 0
        self.superpositions = 0
        # set_port_electrodes set the values and the heat sources but not yet the per-contact
        # state (result): made when read (catch_up) or by the next finish
        self.state_behind = False
        self.port_power = (0.0, 0.0)  # (sum V I, Joule heat) [W] of the values it set
        # the network and power (sum V I, Joule heat) [W] whose state heats the particles: a
        # communication point's solve reports the packing there (observe) but feeds no heat, so
        # that the heat does not depend on how time is cut (Simulation._advance_dem)
        self.fed_network = None
        self.fed_power = (0.0, 0.0)

    # --- the network ---------------------------------------------------------------------------
    def set_network(self, net: ContactNetwork) -> None:
        """A new network: its Kirchhoff system, no port basis yet, the last potentials as the warm
        start."""
        old = self.system
        self.network = net
        self.system = self._system(net)
        self.ports = None
        self.warm = self._warm_start(old)

    def _system(self, net: ContactNetwork, *, timed: bool = True) -> ElectricSystem:
        """The Kirchhoff system of net (its assembly time added to the timings when timed)."""
        c = self.scene.conductivity
        system = ElectricSystem(net, self.kinds, solver=c.solver,
                                tol=c.hypre_convergence_tolerance,
                                maxiter=c.hypre_max_iterations, log=self.log,
                                full_output=c.hypre_full_output)
        if timed:
            self.timings["assembly"] += system.assembly_seconds
        return system

    def _warm_start(self, old):
        """Node potentials of the previous solve, as a warm start on the new network."""
        if old is None or self.result is None:
            return None
        pot = self.result.particle_potential
        net = self.network
        N = net.n_nodes
        full = np.zeros(N + net.n_meshes)
        ok = net.node_of_particle >= 0
        full[net.node_of_particle[ok]] = np.nan_to_num(pot[ok])
        full[N:] = np.nan_to_num(self.result.state.mesh_voltage)
        return full

    # --- solving -------------------------------------------------------------------------------
    def ensure_ports(self) -> PortRelation:
        """The port basis of the current network (k unit solves, counted and timed), kept until
        the network changes."""
        if self.ports is None:
            t = time.perf_counter()
            self.ports = port_relation(self.system)
            self.solves += len(self.values)
            self.timings["solve"] += time.perf_counter() - t
        return self.ports

    def solve_current(self, *, feed: bool = True) -> None:
        """Solve the network for the current values (from the port basis when it is kept);
        feed=False: the result is reported but the heat sources and fed power stay (finish)."""
        if self.want_ports:
            state = self.ensure_ports().state(self.values)
        else:
            t = time.perf_counter()
            state = self.system.solve(self.values, x0=self.warm)
            self.solves += 1
            self.timings["solve"] += time.perf_counter() - t
        self.finish(state, feed=feed)

    def superpose(self) -> None:
        """The state of the current values on the unchanged network, from its port basis."""
        self.finish(self.ensure_ports().state(self.values))
        self.superpositions += 1

    def finish(self, state: ElectricState, *, feed: bool = True) -> None:
        """Result, heating and (feed) heat sources and fed power of a new electric state."""
        if feed:
            self.account()  # the power in effect so far (it changes now)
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
        self.state_behind = False
        if feed:
            self.fed_network = net
            self.fed_power = (float(self.result.joule_power), float(heat or 0.0))
            self.heat_sources(qp)

    # --- electrode values ----------------------------------------------------------------------
    def check_values(self, values) -> np.ndarray:
        """values as an array, one finite number per electrode (SceneError naming the electrode
        otherwise)."""
        u = np.asarray(values, float)
        if u.shape != self.values.shape:
            raise SceneError(f"{u.size} electrode values for the {len(self.values)} electrodes "
                             f"{', '.join(self.electrode_ids)}: give one value each",
                             key="values", value=u.tolist())
        for mid, x in zip(self.electrode_ids, u.tolist()):
            if not math.isfinite(x):
                raise SceneError(f"electrode {mid!r}: value {x!r} is not finite", key="value",
                                 value=x)
        return u

    def set_values(self, u: np.ndarray) -> None:
        """New electrode values (checked); one superposition on an unchanged solved network."""
        if np.array_equal(u, self.values) and not self.state_behind:
            return
        self.values = u.copy()
        if self.system is None or not self.solve_enabled:
            return
        self.superpose()

    def port_outputs(self, values) -> PortOutputs:
        """The electrodes for `values` on the current network from its port relation (built),
        leaving the state as it is (Simulation.port_outputs)."""
        y, v, i, power = self.ports.port_values(values)
        r = probes.resistance(v[0], v[1], i[0]) if len(v) == 2 else math.nan
        # tuple.__new__: the NamedTuple without its Python-level __new__ (this runs every FMU step)
        return tuple.__new__(PortOutputs, (y, v, i, power, r))

    def set_port_values(self, u: list, source: np.ndarray) -> PortOutputs:
        """The values u set at the cost of the port relation: the heat sources (N,) [W] in
        `source` from the relation's quadratic form, the per-contact state left behind (made by
        catch_up); returns the port outputs."""
        self.account()  # the power in effect so far (it changes now)
        self.values = np.array(u)
        self.state_behind = True
        if self.scene.conductivity.enable_electric_heating:
            form = self.ports.joule_form(len(source))
            form.sources(u, out=source)
            total = form.total(u)
        else:
            source[:] = 0.0
            total = 0.0
        po = self.port_outputs(u)
        self.port_power = (po.power, total)
        return po

    def catch_up(self) -> None:
        """The per-contact state of the values that set_port_values set."""
        if self.state_behind and self.ports is not None and self.solve_enabled:
            self.superpose()

    def power_now(self) -> tuple[float, float]:
        """(sum V I [W] fed in by the electrodes, Joule heat sources [W]) in effect now."""
        res = self.result
        if res is None or not self.solve_enabled:
            return 0.0, 0.0
        if self.state_behind:  # set_port_values' values: the port power, the form's heat
            return self.port_power
        return self.fed_power

    def mesh_values(self):
        """(voltages [V], currents [A]) of the electrodes now."""
        self.catch_up()
        if self.result is None:
            nan = np.full(len(self.values), np.nan)
            v = np.where([k == "voltage" for k in self.kinds], self.values, nan)
            i = np.where(np.isnan(v), self.values, nan)
            if not self.solve_enabled:
                return v, np.where(np.isnan(v), self.values, 0.0)
            return v, i
        st = self.result.state
        return st.mesh_voltage.copy(), st.mesh_current.copy()

    # --- saved state ---------------------------------------------------------------------------
    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays) of the electrics: values, counters, the network with its system
        solution, the result (with its own network when that is not the current one), the port
        basis and the warm start."""
        self.catch_up()
        d = {"values": [float(v) for v in self.values], "solve_enabled": bool(self.solve_enabled),
             "solves": int(self.solves), "superpositions": int(self.superpositions)}
        arrays = {"warm": np.asarray(self.warm)} if self.warm is not None else {}

        def put(prefix, obj):
            meta, a = obj.export_state()
            arrays.update({prefix + k: v for k, v in a.items()})
            return plain(meta)

        if self.network is not None:
            d["network"] = put("net/", self.network)
        if self.system is not None:
            d["system"] = {"has_solution": self.system.solution is not None}
            if self.system.solution is not None:
                arrays["system/x"] = self.system.solution
        res = self.result
        if res is not None:
            r = {k: plain(getattr(res, k)) for k in RESULT_PLAIN}
            if res.network is not self.network:  # built anew but not solved yet
                r["network"] = put("rnet/", res.network)
            r["state"] = put("state/", res.state)
            for k in RESULT_ARRAYS:
                if getattr(res, k) is not None:
                    arrays[f"result/{k}"] = getattr(res, k)
            d["result"] = r
        if self.fed_network is not None:
            fed = {"power": [float(x) for x in self.fed_power]}
            if self.fed_network is not self.network:  # a communication point's network reported
                fed["network"] = put("fnet/", self.fed_network)
            d["fed"] = fed
        if self.ports is not None:
            metas, a = self.ports.export_state()
            arrays.update({"ports/" + k: v for k, v in a.items()})
            d["ports"] = plain(metas)
        return d, arrays

    def import_state(self, d: dict, reader, x_scene: np.ndarray) -> None:
        """Restore `export_state` into this fresh ElectricBed (header `d`, reader over the arrays;
        x_scene: the saved particle centres, the network's x where it holds none). Nothing is
        solved: the system, the state and the port basis are rebuilt from the arrays."""
        v = reader.value
        n = len(self.scene.particles.radius)
        values = np.array(v(d, "values", list, "sim"), float)
        if values.shape != self.values.shape:
            reader.fail(f"{values.size} electrode values, the scene has {self.values.size} "
                        "electrodes")
        for k, x in enumerate(values.tolist()):  # a NaN value would reach every later solve
            # (and 1e300 V overflows P = G dV^2: bounded as the scene bounds it)
            reader.number(f"sim.values[{k}]", x, lo=-MAGNITUDE_MAX, hi=MAGNITUDE_MAX,
                          why=f"the value of electrode {self.electrode_ids[k]!r} is not a finite "
                              f"number within |x| <= {MAGNITUDE_MAX:g}")
        self.values = values
        self.solve_enabled = v(d, "solve_enabled", bool, "sim")
        self.solves = reader.number("sim.solves", v(d, "solves", int, "sim"), lo=0,
                                    why="not a count >= 0")
        self.superpositions = reader.number("sim.superpositions", v(d, "superpositions", int,
                                                                     "sim"),
                                            lo=0, why="not a count >= 0")
        self.warm = (reader.finite("warm", reader.array("warm", "f", ndim=1, dtype=float))
                     if reader.has("warm") else None)
        k = len(self.electrode_ids)

        def network(meta, prefix):
            net = ContactNetwork.import_state(meta, reader.sub(prefix), n, k)
            net.x = x_scene if net.x is None else net.x
            _check_network(net, reader.sub(prefix))
            return net

        if "network" in d:
            self.network = network(v(d, "network", dict, "sim"), "net/")
            self.system = self._system(self.network, timed=False)
            sd = v(d, "system", dict, "sim")
            if v(sd, "has_solution", bool, "system"):
                self.system.set_solution(reader.finite("system/x", reader.array(
                    "system/x", "f", shape=(self.system.n_unknowns,), dtype=float),
                    what="a finite potential [V]"))
        if "result" in d:
            if self.network is None:
                reader.fail("holds an electric result without its network")
            self.result = self._import_result(v(d, "result", dict, "sim"), reader, network)
        self._import_fed(d, reader, network)
        if "ports" in d:
            if self.system is None:
                reader.fail("holds a port basis without its network")
            self.ports = PortRelation.import_state(from_plain(v(d, "ports", list, "sim")),
                                                   reader.sub("ports/"), self.system)

    def _import_fed(self, d: dict, reader, network) -> None:
        """The fed network and power of `export_state` (a state without them, of an older
        GranuCond: the current network and the result's power, as that GranuCond heated)."""
        self.fed_network = self.network
        res = self.result
        self.fed_power = ((float(res.joule_power), float(res.heating_power or 0.0))
                          if res is not None else (0.0, 0.0))
        if "fed" not in d:
            return
        fed = reader.value(d, "fed", dict, "sim")
        power = reader.value(fed, "power", list, "fed")
        if len(power) != 2 or not all(isinstance(x, (int, float)) and math.isfinite(x)
                                      for x in power):
            reader.fail(f"fed power {power!r} is not two finite numbers [W]")
        self.fed_power = (float(power[0]), float(power[1]))
        if "network" in fed:
            self.fed_network = network(reader.value(fed, "network", dict, "fed"), "fnet/")

    def _import_result(self, rd: dict, reader, network) -> Result:
        n = len(self.scene.particles.radius)
        net = self.network
        if "network" in rd:  # the result's network is not the current one
            net = network(reader.value(rd, "network", dict, "result"), "rnet/")
        state = ElectricState.import_state(from_plain(reader.value(rd, "state", dict, "result")),
                                           reader.sub("state/"), net)
        shapes = {"particle_heat": (n,), "particle_potential": (n,), "pair_heat": (len(net.G),),
                  "wall_heat": (len(net.wG),)}
        kw = {k: (reader.array(f"result/{k}", "f", shape=shapes[k], dtype=float)
                  if reader.has(f"result/{k}") else None) for k in RESULT_ARRAYS}
        if kw["particle_potential"] is None:
            reader.fail("missing entry 'result/particle_potential'")
        for name in ("particle_heat", "pair_heat", "wall_heat"):  # G dV^2 >= 0, also rounded
            if kw[name] is not None:
                reader.finite(f"result/{name}", kw[name], lo=0.0, what="a Joule heat [W]")
        # NaN: a particle no path joins to an electrode (no potential); never infinite
        reader.entries("result/particle_potential", kw["particle_potential"],
                       ~np.isinf(kw["particle_potential"]), "not a potential [V]")
        kw.update({k: from_plain(rd.get(k)) for k in RESULT_PLAIN})
        for k in ("joule_power", "heating_power"):  # sums of G dV^2 >= 0
            if kw[k] is not None:
                reader.number(f"sim.result.{k}", kw[k], lo=0.0, why="not a power [W] >= 0")
        return Result(network=net, state=state, **kw)


# the network's entries that hold a conductance [S] (>= 0: a vanished contact is 0)
_CONDUCTANCES = ("G", "wG")


def _check_network(net, reader) -> None:
    """Refuse (StateError naming the entry) a restored network whose conductances [S] are not
    finite and >= 0, whose radii [m] are not > 0, or whose other float arrays (positions [m],
    contact geometry) are not finite."""
    _, arrays = net.export_state()  # {entry: array}, the entries the state file holds
    for name, a in arrays.items():
        if a.dtype.kind != "f":
            continue  # (the indices are range-checked where they are read)
        if name in _CONDUCTANCES:
            reader.finite(name, a, lo=0.0, what="a conductance [S]")
        elif name == "r":
            reader.finite(name, a, lo=0.0, lo_open=True, what="a radius [m]")
        else:
            reader.finite(name, a)
