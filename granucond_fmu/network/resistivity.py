"""Temperature-dependent resistivity of a bed: when the network is solved again, how far a static
bed may advance before it is, and when a run stops as a thermal runaway.

Each material's rho(T) is a `materials.ResistivityLaw` (constant, linear coefficient, or table). A
contact's resistivity is the mean of its two sides at their temperatures (a sphere's own; an
electrode's at its bath temperature, or its law's reference temperature for an adiabatic mesh).

    re-solve   when max_i |rho_i(T_i) - rho_i,solved| / rho_i,solved > resistivity_tolerance over the
               conducting spheres (rho_i,solved: the resistivity the conductances were made with)
    segment    a static bed advances its heat by dt = b / max_i |d ln rho_i/dt| between checks,
               b = max(tol - change so far, tol/4): the change at a check exceeds the tolerance by
               the curvature of rho(t) over one segment at most, so the resistivities a solve uses
               lie within about 1.25 tol of the true ones (the DEM checks every chunk of steps)
    runaway    a conducting sphere above runaway_temperature, a non-finite temperature, or a
               temperature outside its law's range (a table's ends, a linear law's rho = 0) stops
               the run with a SimulationError naming the sphere, T, rho and the time

Under a fixed current a positive coefficient feeds back: P = I^2 R(T) grows with T, and for
I^2 dR/dT above the cooling conductance the temperature grows exponentially (thermal runaway).
"""

from __future__ import annotations

import math

import numpy as np

from granucond_fmu.errors import SceneError, SimulationError
from granucond_fmu.materials import (
    material_indices,
    resistivity_laws,
    sphere_resistivity,
    sphere_resistivity_slope,
)


class ResistivityCoupling:
    """rho(T) bookkeeping of a scene whose resistivity depends on temperature (see the module
    docstring); `active(scene)` says whether a scene needs one."""

    def __init__(self, scene):
        self.scene = scene
        self.mat = material_indices(scene)
        names = scene.conducting_materials()
        self.conducting = np.array([m.name in names for m in scene.materials])[self.mat]
        self.rho_mesh  # noqa: B018  (an electrode outside its law is refused now)
        self.rho_solved: np.ndarray | None = None  # sphere rho [Ohm m] of the network's G

    @property
    def tolerance(self) -> float:
        """resistivity_tolerance [-] of the scene."""
        return float(self.scene.conductivity.resistivity_tolerance)

    @property
    def runaway_temperature(self) -> float:
        """runaway_temperature [K] of the scene."""
        return float(self.scene.conductivity.runaway_temperature)

    @property
    def laws(self) -> list:
        """The materials' ResistivityLaws, read from the scene when asked for (a parameter
        changed after construction, such as an FMU's resistivity, is in them)."""
        return resistivity_laws(self.scene)

    @property
    def rho_mesh(self) -> np.ndarray:
        """rho (M,) [Ohm m] of the electrodes: at the bath temperature, or the law's T0 for an
        adiabatic mesh (or without heat transfer); SceneError for one outside its law."""
        scene = self.scene
        laws = self.laws
        midx = scene.material_index()
        heat_on = scene.heat_transfer is not None
        rho_m = []
        for m in scene.electrodes():
            law = laws[midx[m.material]]
            T = m.temperature if (heat_on and m.temperature is not None) else law.T0
            rho_m.append(float(law.at(T)))
            if not rho_m[-1] > 0.0:
                lo, hi = law.range()
                raise SceneError(f"electrode {m.id!r} (material {m.material!r}) at {T!r} K lies "
                                 f"outside its resistivity law (rho(T) > 0 on {lo:.6g} .. "
                                 f"{hi:.6g} K)", key="temperature", value=T, file=scene.file)
        return np.array(rho_m, float)

    @staticmethod
    def active(scene) -> bool:
        """True when a conducting material or an electrode's material has rho(T); SceneError when
        it has no temperatures to follow (no [enable_heat_transfer])."""
        laws = resistivity_laws(scene)
        if not any(law.depends_on_temperature for law in laws):
            return False  # every scene with constant rho: no set of N material names
        names = scene.conducting_materials() | {m.material for m in scene.electrodes()}
        dep = [(k, m) for k, m in enumerate(scene.materials)
               if m.name in names and laws[k].depends_on_temperature]
        if not dep:
            return False
        k, m = dep[0]
        if scene.heat_transfer is None:
            key = ("resistivityTable" if m.resistivityTable is not None
                   else "temperatureCoefficientOfResistivity")
            raise SceneError(f"material {m.name!r} {key}: a temperature-dependent resistivity "
                             "needs temperatures, but the scene has no [enable_heat_transfer]",
                             key=key, value=getattr(m, key), file=scene.file,
                             line=scene.line_of("material", k, key),
                             hint="add [enable_heat_transfer] (initial_temperature = ...), or "
                             "remove the key for a constant resistivity")
        return True

    def sphere_rho(self, T) -> np.ndarray:
        """rho (N,) [Ohm m] of the spheres at temperatures T (N,) [K] (NaN outside a law)."""
        return sphere_resistivity(self.laws, self.mat, T)

    def change(self, rho) -> float:
        """max relative change of the conducting spheres' rho since the last solve [-]."""
        if self.rho_solved is None:
            return math.inf
        c = self.conducting
        ref = self.rho_solved[c]
        if not len(ref):
            return 0.0
        return float(np.max(np.abs(rho[c] - ref) / ref))

    def rate(self, T, dTdt, rho) -> float:
        """max_i |d ln rho_i / dt| [1/s] of the conducting spheres at temperatures T (N,) [K]
        changing at dTdt (N,) [K/s] (the heat equation's right-hand side over C), rho (N,)
        [Ohm m] their resistivities at T (sphere_rho(T))."""
        c = self.conducting
        if not c.any():
            return 0.0
        slope = sphere_resistivity_slope(self.laws, self.mat, T)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs(slope[c] * np.asarray(dTdt)[c] / rho[c])
        r = r[np.isfinite(r)]
        return float(r.max()) if len(r) else 0.0

    def segment(self, T, dTdt, rho) -> float:
        """The heat advance [s] of a static bed before the next check (module docstring), from
        temperatures T [K], their rates dTdt [K/s] and the resistivities rho [Ohm m] at T (their
        change since the last solve)."""
        change = self.change(rho)
        rate = self.rate(T, dTdt, rho)
        if rate <= 0.0:
            return math.inf
        budget = max(self.tolerance - change, 0.25 * self.tolerance)
        return budget / rate

    def check(self, T, rho, time: float, resistance=None) -> None:
        """SimulationError for a runaway or a temperature outside a law (module docstring); T, rho:
        the spheres' temperatures [K] and resistivities [Ohm m] now, time [s]."""
        c = self.conducting
        if not c.any():
            return
        idx = np.flatnonzero(c)
        Tc = T[idx]
        bad = ~np.isfinite(Tc)
        if bad.any():
            k = int(idx[np.flatnonzero(bad)[0]])
            raise SimulationError(
                f"thermal runaway at t = {time:.6g} s: sphere {k} has temperature {T[k]!r} K "
                "(not finite); the run stops here", sphere=k, temperature=float(T[k]), time=time)
        k = int(idx[np.argmax(Tc)])
        name = self.scene.materials[self.mat[k]].name
        rs = "" if resistance is None else f"; bed resistance {resistance:.6g} Ohm"
        if T[k] > self.runaway_temperature:
            raise SimulationError(
                f"thermal runaway at t = {time:.6g} s: sphere {k} (material {name!r}) reached "
                f"T = {T[k]:.6g} K > runaway_temperature = {self.runaway_temperature:g} K, "
                f"rho = {rho[k]:.6g} Ohm m{rs}. The Joule heat grows with the "
                "resistivity faster than the bed cools: lower the current, cool the bed (heat "
                "baths), or raise runaway_temperature if the temperature is meant",
                sphere=k, temperature=float(T[k]), time=time, resistivity=float(rho[k]))
        out = idx[~np.isfinite(rho[idx])]
        if len(out):
            k = int(out[0])
            law = self.laws[self.mat[k]]
            lo, hi = law.range()
            name = law.name
            raise SimulationError(
                f"t = {time:.6g} s: sphere {k} (material {name!r}) at T = {T[k]:.6g} K lies "
                f"outside its resistivity law (rho(T) > 0 holds on {lo:.6g} .. {hi:.6g} K"
                f"{'; a resistivityTable is not extrapolated' if law.table_T else ''}){rs}",
                sphere=k, temperature=float(T[k]), time=time)
