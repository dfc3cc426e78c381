"""Heat transfer through the contact network (Aspherix's `enable_heat_transfer`): conduction, sources.

    H_ij = 2 k_ij a_ij                  contact conductance [W/K], k_ij = 2 k_i k_j / (k_i + k_j)
    a = sqrt(A / pi)                    contact radius [m] of the same area model as the electrics
                                        (overlap circle or Hertz pi R* delta, delta corrected by
                                        (Y*/Y*_orig)^(2/3) when use_heat_conduction_area is on)
    C_i dT_i/dt = sum_j H_ij (T_j - T_i) + sum_walls H_iw (T_w - T_i) + q_i     C_i = m_i c_i [J/K]

(Batchelor & O'Brien 1977 give H = 2 k a for a small contact; LIGGGHTS fix heat/gran/conduction.)
Integrated explicitly (forward Euler, as LIGGGHTS); the step must satisfy dt <= min_i C_i / sum H_i
(Gershgorin bound of the conduction matrix: the update is then a convex combination, so no
temperature leaves the range of its neighbours). Meshes with a temperature are heat baths; the others
are adiabatic. The sources q_i [W] are overwritten by each electric solve with its Joule heat
(`set_sources`), not accumulated. Pair fluxes are antisymmetric, so without baths and sources the
total thermal energy sum C_i T_i is conserved to round-off.

Works on any contact list (PairContacts / WallContacts of contacts.py): a static packing, the DEM's
contacts, or another engine's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from granucond_fmu.geometry.builds import by_size, two_builds
from granucond_fmu.geometry.contacts import PairContacts, WallContacts
from granucond_fmu.network.electrical_contact import pair_contact_area, wall_contact_area
from granucond_fmu.errors import SceneError
from granucond_fmu.materials import material_indices, pair_table
from granucond_fmu.scene.schema import ELECTRICAL_CONDUCTIVITY, HEAT_TRANSFER
from granucond_fmu.scene.settings import scene_key, table_values
from granucond_fmu.thermal.fixed_graph import advance_explicit, rates_into, rates_reference


@dataclass
class HeatSettings:
    """Settings of heat transfer, SI units; the fields that are scene keys carry their names and
    defaults (scene.schema, written there once).

    initial_temperature [K] of every particle (or an (N,) array) and interval, DEM steps per heat
    step (the heat step is interval * dt), of [enable_heat_transfer]; contact_area "overlap" |
    "hertz" and use_heat_conduction_area (correct the overlap by (Y*/Y*_orig)^(2/3)) of
    [enable_electrical_conductivity], the electrics' contact area; mesh_temperature: {mesh id:
    T [K]} for meshes that are heat baths (others exchange no heat)."""

    initial_temperature: float | np.ndarray = scene_key(HEAT_TRANSFER, "initial_temperature")
    mesh_temperature: dict = field(default_factory=dict)
    contact_area: str = scene_key(ELECTRICAL_CONDUCTIVITY, "contact_area")
    use_heat_conduction_area: bool = scene_key(ELECTRICAL_CONDUCTIVITY,
                                               "use_heat_conduction_area")
    interval: int = scene_key(HEAT_TRANSFER, "interval")

    @classmethod
    def from_scene(cls, scene) -> "HeatSettings":
        """The heat settings of a scene with [enable_heat_transfer]: its keys, the contact-area
        keys of [enable_electrical_conductivity] and the meshes' bath temperatures [K]."""
        return cls(**table_values(cls, scene.heat_transfer, HEAT_TRANSFER),
                   **table_values(cls, vars(scene.conductivity), ELECTRICAL_CONDUCTIVITY),
                   mesh_temperature={m.id: m.temperature for m in scene.meshes
                                     if m.temperature is not None})


def pair_conductance(i, j, d, r, mat, k_pair, ratio, hertz):
    """H = 2 k a [W/K] of sphere pairs (i, j) at centre distance d [m]; k_pair (nm, nm) [W/m/K] the
    harmonic mean of the conductivities, ratio (nm, nm) the overlap correction; hertz: area pi R*
    delta (else the overlap circle). Parallel over the pairs from PARALLEL_MIN of them on."""
    return by_size(len(i), _pair_conductance, _pair_conductance_serial)(i, j, d, r, mat, k_pair,
                                                                         ratio, hertz)


def _pair_conductance(i, j, d, r, mat, k_pair, ratio, hertz):
    n = i.shape[0]
    H = np.empty(n)
    for e in nb.prange(n):
        a = mat[i[e]]
        b = mat[j[e]]
        # the same (corrected) contact area as the electrics: a = sqrt(A / pi)
        area = pair_contact_area(r[i[e]], r[j[e]], d[e], ratio[a, b], hertz)
        H[e] = 2.0 * k_pair[a, b] * math.sqrt(area / math.pi)
    return H


# parallel and serial builds (geometry/builds.py): a small bed compiles only the serial one
_pair_conductance, _pair_conductance_serial = two_builds(_pair_conductance)


def wall_conductance(r, h, k, ratio, hertz):
    """H = 2 k a [W/K] of sphere-wall contacts: radius r [m], centre distance h [m], k [W/m/K];
    a = sqrt(A / pi) with A the electrics' (corrected) wall contact area."""
    area = wall_contact_area(r, h, ratio, hertz)
    return 2.0 * np.asarray(k, float) * np.sqrt(area / np.pi)


@nb.njit(cache=True)
def heat_rates(T, pi, pj, H, wp, wH, wT, q):
    """dE_i/dt [W] of each particle: conduction of pairs (pi, pj, H [W/K]) and of wall contacts
    (wp, wH [W/K], bath temperature wT [K]) plus the sources q [W]; also the heat into the baths [W]."""
    out = np.empty_like(q)
    into_baths = rates_into(out, T, pi, pj, H, wp, wH, wT, q)
    return out, into_baths


def heat_rates_reference(T, pi, pj, H, wp, wH, wT, q):
    """numpy version of `heat_rates` (for tests)."""
    return rates_reference(T, pi, pj, H, wp, wH, wT, q)


class HeatTransfer:
    """Particle temperatures of a scene (scene particle order) under conduction and sources.

    Needs thermalConductivity [W/m/K], thermalCapacity [J/kg/K] and density [kg/m^3] of the particle
    materials (and thermalConductivity of the bath meshes). mass (N,) [kg] may be given (the DEM's)."""

    def __init__(self, scene, settings: HeatSettings | None = None, mass=None):
        s = settings or HeatSettings()
        if s.contact_area not in ("overlap", "hertz"):
            raise SceneError(f"contact_area must be 'overlap' or 'hertz', got {s.contact_area!r}",
                             key="contact_area", value=s.contact_area)
        if not (isinstance(s.interval, int) and s.interval >= 1):
            raise SceneError(f"heat interval must be an integer >= 1, got {s.interval!r}",
                             key="interval", value=s.interval)
        self.settings = s
        self.scene = scene
        p = scene.particles
        self.r = np.ascontiguousarray(p.radius, float)
        n = len(self.r)
        self.mat = material_indices(scene)
        mats = scene.materials
        used = sorted(set(self.mat.tolist()))
        for k in used:
            m = mats[k]
            keys = ["thermalConductivity", "thermalCapacity"] + (["density"] if mass is None
                                                                 else [])
            for key in keys:
                if getattr(m, key) is None:
                    raise SceneError(f"material {m.name!r} has no {key}, which heat transfer "
                                     "needs", key=key, value=None)
        table = pair_table(scene)
        self.k_pair = table.k
        if mass is None:
            rho = np.array([m.density or np.nan for m in mats])[self.mat]
            mass = rho * 4.0 / 3.0 * np.pi * self.r ** 3
        cap = np.array([m.thermalCapacity or np.nan for m in mats])[self.mat]
        self.C = np.asarray(mass, float) * cap  # [J/K]
        self.ratio = table.ratio if s.use_heat_conduction_area else np.ones((len(mats), len(mats)))
        self.T = np.broadcast_to(np.asarray(s.initial_temperature, float), (n,)).copy()
        if not np.isfinite(self.T).all():
            raise SceneError("initial_temperature must be finite [K]", key="initial_temperature",
                             value=s.initial_temperature)
        self.source = np.zeros(n)
        ids = [m.id for m in scene.meshes]
        midx = scene.material_index()
        self.bath = {}
        for mid, T in s.mesh_temperature.items():
            if mid not in ids:
                from granucond_fmu.errors import closest

                raise SceneError(f"mesh_temperature: unknown mesh id {mid!r}",
                                 key="mesh_temperature", value=mid, hint=closest(mid, ids))
            mm = mats[midx[scene.mesh_by_id(mid).material]]
            if mm.thermalConductivity is None:
                raise SceneError(f"mesh {mid!r} has a temperature but its material {mm.name!r} has "
                                 "no thermalConductivity", key="thermalConductivity", value=None)
            self.bath[mid] = float(T)
        self.heat_to_baths = 0.0  # [J], integrated
        self.time = 0.0
        self.set_contacts(PairContacts(np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)),
                          WallContacts.empty())

    # --- contacts and sources ------------------------------------------------------------------
    @property
    def bath_ids(self) -> list:
        """The ids of the meshes that are heat baths (scene order): every mesh with a
        temperature, an electrode or not; the others are adiabatic."""
        return [m.id for m in self.scene.meshes if m.id in self.bath]

    def set_contacts(self, pairs: PairContacts, walls: WallContacts, mesh_ids=None):
        """The contacts to conduct through; walls.mesh indexes mesh_ids (default: the scene's
        electrode order, as the electrics use). Only wall contacts of bath meshes conduct: give
        mesh_ids = bath_ids and the wall contacts of those meshes for a bath that is no
        electrode (a heated die wall)."""
        hertz = self.settings.contact_area == "hertz"
        self.pi = np.ascontiguousarray(pairs.i, np.int64)
        self.pj = np.ascontiguousarray(pairs.j, np.int64)
        self.H = pair_conductance(self.pi, self.pj, np.ascontiguousarray(pairs.d, float), self.r,
                                  self.mat, self.k_pair, self.ratio, hertz)
        if mesh_ids is None:
            mesh_ids = self.scene.conductivity.meshes if self.scene.conductivity else []
        midx = self.scene.material_index()
        wk, wT, wH = [], [], []
        for c, mid in enumerate(mesh_ids):
            if mid not in self.bath:
                continue
            sel = np.flatnonzero(walls.mesh == c)
            wk.append(sel)
            mb = midx[self.scene.mesh_by_id(mid).material]
            p = walls.particle[sel]
            k = self.k_pair[self.mat[p], mb]
            wH.append(wall_conductance(self.r[p], walls.h[sel], k, self.ratio[self.mat[p], mb],
                                       hertz))
            wT.append(np.full(len(sel), self.bath[mid]))
        sel = np.concatenate(wk) if wk else np.empty(0, np.int64)
        self.wp = np.ascontiguousarray(walls.particle[sel], np.int64)
        self.wH = np.concatenate(wH) if wH else np.empty(0)
        self.wT = np.concatenate(wT) if wT else np.empty(0)

    def set_sources(self, q):
        """Heat sources [W] per particle, overwriting the last ones (the Joule heat of a solve)."""
        q = np.asarray(q, float)
        if q.shape != self.source.shape:
            raise SceneError(f"heat sources must have shape {self.source.shape}, got {q.shape}",
                             key="heat_source", value=q.shape)
        self.source[:] = q

    # --- integration ---------------------------------------------------------------------------
    def stable_step(self) -> float:
        """The largest explicit step [s]: min_i C_i / sum of the conductances at i. Kept for the
        graph it was computed on: the same array objects pi, pj, H, wp, wH and C (set_contacts
        and import_state make new ones, so a changed graph is computed anew)."""
        kept = getattr(self, "_stable", None)
        if kept is not None:
            g = kept[0]
            if (g[0] is self.pi and g[1] is self.pj and g[2] is self.H and g[3] is self.wp
                    and g[4] is self.wH and g[5] is self.C):
                return kept[1]
        lim = self._stable_step()
        self._stable = ((self.pi, self.pj, self.H, self.wp, self.wH, self.C), lim)
        return lim

    def _stable_step(self) -> float:
        s = np.zeros(len(self.T))
        np.add.at(s, self.pi, self.H)
        np.add.at(s, self.pj, self.H)
        np.add.at(s, self.wp, self.wH)
        with np.errstate(divide="ignore"):
            lim = np.where(s > 0, self.C / s, np.inf)
        return float(lim.min()) if len(lim) else math.inf

    def step(self, dt: float) -> None:
        """One explicit step of dt [s]; SceneError when dt exceeds the stable step."""
        lim = self.stable_step()
        if not dt <= lim:
            raise SceneError(f"heat step dt = {dt:.4g} s exceeds the explicit stability limit "
                             f"{lim:.4g} s (min C/sum H); use a smaller step or advance(), which "
                             "sub-steps", key="dt", value=dt)
        rate, baths = heat_rates(self.T, self.pi, self.pj, self.H, self.wp, self.wH, self.wT,
                                 self.source)
        self.T += dt * rate / self.C
        self.heat_to_baths += dt * baths
        self.time += dt

    # False: `advance` is `advance_reference` (the FMU benchmark's before/after, tests)
    kernel = True

    def advance(self, duration: float, safety: float = 0.9) -> int:
        """Integrate over duration [s] in equal sub-steps within safety * the stable step; returns
        the number of steps. The steps of `step`, all in one kernel (fixed_graph.py: the same
        temperatures, heat into the baths and time to the bit)."""
        if not self.kernel:
            return self.advance_reference(duration, safety)
        stable = self.stable_step()
        lim = stable * safety
        n = max(1, math.ceil(duration / lim)) if math.isfinite(lim) else 1
        dt = duration / n
        if not dt <= stable:  # a safety > 1: step() raises its stability error
            self.step(dt)
        rate = getattr(self, "_rate", None)
        if rate is None or rate.shape != self.T.shape:
            rate = self._rate = np.empty_like(self.T)
        self.heat_to_baths, self.time = advance_explicit(
            self.T, self.C, self.pi, self.pj, self.H, self.wp, self.wH, self.wT, self.source, dt,
            n, rate, float(self.heat_to_baths), float(self.time))
        return n

    def advance_reference(self, duration: float, safety: float = 0.9) -> int:
        """`advance` step by step through `step`, the stability bound computed anew at each step
        (the path before the kernel and the kept bound; for tests and the FMU benchmark's
        before/after)."""
        self._stable = None
        lim = self.stable_step() * safety
        n = max(1, math.ceil(duration / lim)) if math.isfinite(lim) else 1
        for _ in range(n):
            self._stable = None
            self.step(duration / n)
        return n

    # --- probes --------------------------------------------------------------------------------
    def temperature_stats(self) -> tuple[float, float]:
        """(mean, max) particle temperature [K] (NaN without particles): numpy's T.mean() and
        T.max() to the last digit, by their reductions without the wrappers (every FMU step)."""
        n = len(self.T)
        if not n:
            return math.nan, math.nan
        return float(np.add.reduce(self.T)) / n, float(np.maximum.reduce(self.T))

    def thermal_energy(self) -> float:
        """Total thermal energy sum C_i T_i [J] (relative to 0 K)."""
        return float(self.C @ self.T)

    # --- saved state (restart files, FMU states) ------------------------------------------------
    _CONTACT_STATE = ("pi", "pj", "H", "wp", "wH", "wT")

    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays) of the heat transfer now: temperatures [K], sources [W], the
        contacts conducted through and the integrated heat into the baths [J]."""
        arrays = {"T": self.T, "source": self.source}
        arrays.update({k: getattr(self, k) for k in self._CONTACT_STATE})
        return {"heat_to_baths": float(self.heat_to_baths), "time": float(self.time)}, arrays

    def import_state(self, plain: dict, reader) -> None:
        """Restore a state of `export_state` (same scene); reader: a state_file.Reader over the
        arrays (checked: dtypes, shapes, indices within range, and values: temperatures [K]
        finite and > 0, sources [W] finite, conductances [W/K] finite and >= 0, the heat into
        the baths [J] finite, the clock [s] finite and >= 0)."""
        n = len(self.r)
        T = reader.finite("T", reader.array("T", "f", shape=(n,), dtype=np.float64), lo=0.0,
                          lo_open=True, what="a temperature [K]")
        source = reader.finite("source", reader.array("source", "f", shape=(n,),
                                                      dtype=np.float64), what="a finite power [W]")
        pi = reader.index("pi", max(n, 1))
        pj = reader.index("pj", max(n, 1), length=len(pi))
        H = reader.finite("H", reader.array("H", "f", shape=(len(pi),), dtype=np.float64),
                          lo=0.0, what="a thermal conductance [W/K]")
        wp = reader.index("wp", max(n, 1))
        wH = reader.finite("wH", reader.array("wH", "f", shape=(len(wp),), dtype=np.float64),
                           lo=0.0, what="a thermal conductance [W/K]")
        wT = reader.finite("wT", reader.array("wT", "f", shape=(len(wp),), dtype=np.float64),
                           lo=0.0, lo_open=True, what="a bath temperature [K]")
        self.heat_to_baths = reader.number("sim.heat.heat_to_baths", reader.value(
            plain, "heat_to_baths", float, "heat"), why="the heat [J] is not a finite number")
        self.time = reader.number("sim.heat.time", reader.value(plain, "time", float, "heat"),
                                  lo=0.0, why="the heat transfer's clock [s] is not a finite "
                                  "number >= 0")
        self.T, self.source = T, source
        self.pi, self.pj, self.H, self.wp, self.wH, self.wT = pi, pj, H, wp, wH, wT
