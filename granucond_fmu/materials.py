"""The material pair table of a scene: every per-(material a, material b) quantity, derived once;
and each material's resistivity as a function of temperature (ResistivityLaw, at the end).

    pair_table(scene) -> PairTable        arrays (n_mat, n_mat), index = the scene's material order
    resistivity_laws(scene) -> [ResistivityLaw]; sphere_resistivity(laws, mat, T) -> rho (N,)

The network (conductances, heating prefactors), the heat transfer (conductances, area correction)
and the DEM (contact stiffness, damping, friction) all read their pair values from here:

    1/Y* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b                        effective Young's modulus [Pa]
    1/G* = 2 (2 - nu_a)(1 + nu_a)/E_a + 2 (2 - nu_b)(1 + nu_b)/E_b    effective shear modulus [Pa]
    rho  = (rho_a + rho_b)/2        contact resistivity [Ohm m] (two half-contacts in series, Holm)
    k    = 2 k_a k_b / (k_a + k_b)  thermal conductivity of the contact [W/m/K] (harmonic mean)
    ratio = (Y*/Y*_orig)^(2/3)      contact-area correction [-] (use_heat_conduction_area): Hertz
                                    gives delta ~ Y*^(-2/3), so this maps the overlap of softened
                                    particles onto that of the original stiffness (E_orig = E when
                                    youngsModulusOriginal is not given); 1 when the correction is off
                                    or no material has youngsModulusOriginal
    alpha = contactResistancePrefactor [-], beta = electricHeatingPrefactor [-],
    restitution = coefficientRestitution [-], friction = coefficientFriction [-],
    rolling_friction = coefficientRollingFriction [-] (None: 0, no rolling resistance)
    of the pair's [[material_interaction]] (scene.interaction(a, b): the first entry that names it)

A value the scene does not give is NaN (a material without E or nu: no Y*, G*, ratio 1; a pair
without an interaction: no alpha, restitution, ...), except beta, which is 0 unless electric heating
is on and the pair's interaction lacks it (then NaN). The table does not judge: each user checks the
keys it needs and raises the SceneError that names them (the network only for touching pairs).
The arrays are read-only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granucond_fmu.scene.schema import REFERENCE_TEMPERATURE  # [K], referenceTemperature default


def effective_modulus(E1, nu1, E2, nu2):
    """Y* [Pa] of two elastic bodies (Young's moduli E [Pa], Poisson ratios nu [-]):
    1/Y* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2."""
    return 1.0 / ((1.0 - nu1 ** 2) / E1 + (1.0 - nu2 ** 2) / E2)


def effective_shear_modulus(E1, nu1, E2, nu2):
    """G* [Pa] of Mindlin's tangential stiffness: 1/G* = 2 (2 - nu1)(1 + nu1)/E1 + 2 (2 - nu2)(1 + nu2)/E2."""
    return 1.0 / (2 * (2 - nu1) * (1 + nu1) / E1 + 2 * (2 - nu2) * (1 + nu2) / E2)


def overlap_correction_ratio(Y_eff, Y_eff_original):
    """Factor (Y*/Y*_orig)^(2/3) [-] that maps the overlap of softened particles onto the overlap the
    real (original-stiffness) particles would have under the same force (Hertz: delta ~ Y*^(-2/3))."""
    return (Y_eff / Y_eff_original) ** (2.0 / 3.0)


def pair_resistivity(rho_a, rho_b):
    """Resistivity [Ohm m] of a contact between materials a and b: the mean (rho_a + rho_b)/2, as two
    half-contacts in series (Holm: R = (rho_1 + rho_2)/(4 a))."""
    return 0.5 * (np.asarray(rho_a, float) + np.asarray(rho_b, float))


def pair_conductivity(k_a, k_b):
    """Thermal conductivity [W/m/K] of a contact of materials a and b: 2 k_a k_b / (k_a + k_b)."""
    k_a = np.asarray(k_a, float)
    k_b = np.asarray(k_b, float)
    return 2 * k_a * k_b / (k_a + k_b)


@dataclass(frozen=True)
class PairTable:
    """Per material pair (n_mat, n_mat) arrays of a scene (see the module docstring for the math):
    Ystar, Gstar [Pa], rho [Ohm m], k [W/m/K], ratio, alpha, beta, restitution, friction,
    rolling_friction [-], film (filmResistance [Ohm m^2], 0 where not given); interaction (object
    array): the pair's MaterialInteraction or None, defined (bool): it is not None. names: the material names (the index order)."""

    names: tuple
    interaction: np.ndarray
    defined: np.ndarray
    Ystar: np.ndarray
    Gstar: np.ndarray
    rho: np.ndarray
    k: np.ndarray
    ratio: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    restitution: np.ndarray
    friction: np.ndarray
    rolling_friction: np.ndarray
    film: np.ndarray


def _value(v):
    return np.nan if v is None else v


def pair_table(scene) -> PairTable:
    """The pair table of the scene's materials and interactions (module docstring)."""
    mats = scene.materials
    names = tuple(m.name for m in mats)
    nm = len(mats)
    inter = np.empty((nm, nm), dtype=object)
    defined = np.zeros((nm, nm), bool)
    Ystar = np.full((nm, nm), np.nan)
    Gstar = np.full((nm, nm), np.nan)
    alpha = np.full((nm, nm), np.nan)
    beta = np.zeros((nm, nm))
    e = np.full((nm, nm), np.nan)
    mu = np.full((nm, nm), np.nan)
    mur = np.full((nm, nm), np.nan)
    film = np.zeros((nm, nm))
    heating = scene.conductivity.enable_electric_heating
    # float64 scalars: an unchecked scene's zero modulus gives inf, not a ZeroDivisionError
    E = [None if m.youngsModulus is None else np.float64(m.youngsModulus) for m in mats]
    nu = [None if m.poissonsRatio is None else np.float64(m.poissonsRatio) for m in mats]
    for a, ma in enumerate(mats):
        for b, mb in enumerate(mats):
            it = scene.interaction(ma.name, mb.name)
            inter[a, b] = it
            if None not in (E[a], E[b], nu[a], nu[b]):
                with np.errstate(divide="ignore", invalid="ignore"):
                    Ystar[a, b] = effective_modulus(E[a], nu[a], E[b], nu[b])
                    Gstar[a, b] = effective_shear_modulus(E[a], nu[a], E[b], nu[b])
            if it is None:
                continue
            defined[a, b] = True
            alpha[a, b] = _value(it.contactResistancePrefactor)
            if it.electricHeatingPrefactor is not None:
                beta[a, b] = it.electricHeatingPrefactor
            elif heating:
                beta[a, b] = np.nan  # missing; the network reports it if such a contact exists
            e[a, b] = _value(it.coefficientRestitution)
            mu[a, b] = _value(it.coefficientFriction)
            mur[a, b] = it.coefficientRollingFriction or 0.0
            film[a, b] = it.filmResistance or 0.0
    rho1 = np.array([m.specificElectricalResistance or np.nan for m in mats])
    k1 = np.array([m.thermalConductivity or np.nan for m in mats], float)
    ratio = np.ones((nm, nm))
    if (scene.conductivity.use_heat_conduction_area
            and any(m.youngsModulusOriginal is not None for m in mats)):
        for a, ma in enumerate(mats):
            for b, mb in enumerate(mats):
                if None in (E[a], E[b], nu[a], nu[b]):
                    continue
                with np.errstate(divide="ignore", invalid="ignore"):
                    y0 = effective_modulus(np.float64(ma.youngsModulusOriginal or E[a]), nu[a],
                                           np.float64(mb.youngsModulusOriginal or E[b]), nu[b])
                    ratio[a, b] = overlap_correction_ratio(Ystar[a, b], y0)
    arrays = dict(Ystar=Ystar, Gstar=Gstar, rho=pair_resistivity(rho1[:, None], rho1[None, :]),
                  k=np.ascontiguousarray(pair_conductivity(k1[:, None], k1[None, :])),
                  ratio=ratio, alpha=alpha, beta=beta, restitution=e, friction=mu,
                  rolling_friction=mur, film=film, interaction=inter, defined=defined)
    for v in arrays.values():
        v.flags.writeable = False
    return PairTable(names=names, **arrays)


def material_indices(scene) -> np.ndarray:
    """Material index (into scene.materials) of each sphere, int64 (N,)."""
    names = np.asarray(scene.particles.material, dtype=object)
    out = np.zeros(len(names), np.int64)
    if len(scene.materials) > 1:
        for k, m in enumerate(scene.materials):
            out[names == m.name] = k
    return out


# --- resistivity as a function of temperature ---------------------------------------------------
# Each material's rho(T) [Ohm m]:
#     constant    rho(T) = specificElectricalResistance
#     linear      rho(T) = rho0 (1 + a (T - T0)),  rho0 = specificElectricalResistance,
#                 a = temperatureCoefficientOfResistivity [1/K], T0 = referenceTemperature [K]
#                 (default REFERENCE_TEMPERATURE); valid while rho(T) > 0, i.e. for a > 0 above
#                 T0 - 1/a and for a < 0 below T0 - 1/a (beyond that the law gives no resistivity)
#     table       resistivityTable = [[T1, rho1], [T2, rho2], ...], T strictly increasing, rho > 0,
#                 interpolated linearly; valid on [T1, Tn] only (no extrapolation: a temperature
#                 outside the table is an error that names it, not a guess)
# Outside its range a law returns NaN; the Simulation turns that into an error naming the sphere.



@dataclass(frozen=True)
class ResistivityLaw:
    """rho(T) [Ohm m] of one material (see above): rho0 [Ohm m] at T0 [K] with the linear
    coefficient a [1/K] (0: constant), or a table T [K] -> rho [Ohm m] (then rho0 = a = NaN/0)."""

    name: str
    rho0: float
    coefficient: float = 0.0
    T0: float = REFERENCE_TEMPERATURE
    table_T: tuple | None = None
    table_rho: tuple | None = None

    @property
    def depends_on_temperature(self) -> bool:
        return self.table_T is not None or self.coefficient != 0.0

    def range(self) -> tuple[float, float]:
        """(T_min, T_max) [K] on which the law gives a resistivity > 0 (open at a linear law's
        zero)."""
        if self.table_T is not None:
            return self.table_T[0], self.table_T[-1]
        a = self.coefficient
        if a > 0.0:
            return self.T0 - 1.0 / a, math.inf
        if a < 0.0:
            return -math.inf, self.T0 - 1.0 / a
        return -math.inf, math.inf

    def at(self, T):
        """rho(T) [Ohm m] elementwise (NaN outside `range`)."""
        T = np.asarray(T, float)
        if self.table_T is not None:
            tT = np.asarray(self.table_T)
            rho = np.interp(T, tT, np.asarray(self.table_rho))
            return np.where((T >= tT[0]) & (T <= tT[-1]), rho, np.nan)
        if self.coefficient == 0.0:
            return np.full(T.shape, self.rho0)
        rho = self.rho0 * (1.0 + self.coefficient * (T - self.T0))
        return np.where(rho > 0.0, rho, np.nan)

    def slope(self, T):
        """d rho / dT [Ohm m / K] elementwise (a table: the slope of the segment T lies in)."""
        T = np.asarray(T, float)
        if self.table_T is not None:
            tT, tr = np.asarray(self.table_T), np.asarray(self.table_rho)
            k = np.clip(np.searchsorted(tT, T, side="right") - 1, 0, len(tT) - 2)
            return (tr[k + 1] - tr[k]) / (tT[k + 1] - tT[k])
        return np.full(T.shape, self.rho0 * self.coefficient)


def resistivity_law(m) -> ResistivityLaw:
    """The ResistivityLaw of a Material (its keys checked by Scene.validate)."""
    T0 = m.referenceTemperature if m.referenceTemperature is not None else REFERENCE_TEMPERATURE
    if m.resistivityTable is not None:
        t = np.asarray(m.resistivityTable, float)
        return ResistivityLaw(m.name, math.nan, 0.0, T0, tuple(t[:, 0].tolist()),
                              tuple(t[:, 1].tolist()))
    rho0 = m.specificElectricalResistance
    return ResistivityLaw(m.name, math.nan if rho0 is None else float(rho0),
                          float(m.temperatureCoefficientOfResistivity or 0.0), float(T0))


def resistivity_laws(scene) -> list:
    """The ResistivityLaw of each of the scene's materials (scene order)."""
    return [resistivity_law(m) for m in scene.materials]


def sphere_resistivity(laws, mat, T=None) -> np.ndarray:
    """rho [Ohm m] of each sphere (material indices mat (N,)) at temperatures T (N,) [K]; T None:
    each law at its reference temperature. NaN where T lies outside a law's range."""
    mat = np.asarray(mat, np.int64)
    out = np.empty(len(mat))
    present = np.unique(mat) if len(laws) > 1 else np.array([0])
    for k in present.tolist():
        sel = slice(None) if len(present) == 1 else (mat == k)
        law = laws[k]
        if T is None:
            t = np.full(len(mat) if len(present) == 1 else int(sel.sum()), law.T0)
        else:
            t = np.asarray(T, float)[sel]
        out[sel] = law.at(t)
    return out


def sphere_resistivity_slope(laws, mat, T) -> np.ndarray:
    """d rho / dT [Ohm m / K] of each sphere at temperatures T (N,) [K]."""
    mat = np.asarray(mat, np.int64)
    out = np.zeros(len(mat))
    for k in np.unique(mat).tolist():
        sel = mat == k
        out[sel] = laws[k].slope(np.asarray(T, float)[sel])
    return out
