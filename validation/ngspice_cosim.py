"""The bed inside a power-electronics circuit: GranuCond.fmu co-simulated with ngspice
(granucond_fmu/spice/cosim.py) against ngspice's monolithic transient of the same circuit.

    python -m validation.ngspice_cosim [-o DIR] [--markdown FILE]   # the study, tables, plots

`--markdown FILE` writes its three tables as the figure blocks `cosim-static`, `cosim-die` and
`cosim-buck` of FILE.

Circuits (SI units; the bed between node `bt` and ground, its current measured by `vsense`):

* PULSE, the pulse of a resistance-sintering press: a 10 mF bank at 50 V, a switch closing at
  0.1 ms (ngspice `sw`, Ron 0.1 mOhm), a 10 uH inductor with 5 mOhm ESR, a 2.2 mF capacitor at the
  press terminals (it carries the explicit coupling: see cosim.py) and the bed (~19 mOhm: the
  500-sphere bed of fmu_src/testing.static_scene_toml with the particles' resistivity set to
  1.6e-5 Ohm m in the scene, a graphite-like powder).
  tau = sqrt(L C) = 316 us; damping ratio ~0.4: an under-damped pulse of ~1 ms.
* BUCK, a buck converter feeding the bed: 12 V, an ideal switch driven by a 20 kHz PULSE at duty
  0.15, a freewheeling diode, L = 10 uH (2 mOhm), C = 2.2 mF at the bed.

The static study: for h = tau/10 ... tau/1000 (each an integer fraction of tau/10, so that every
run lands on the comparison grid t = j tau/10), explicit and implicit coupling, the maximum error
of the bed current and voltage on that grid over the run, divided by their maximum, and the error
of the energy delivered at the end, against the monolithic ngspice run of the circuit with the bed
as a resistor (the reduced subcircuit: exact for a two-electrode DC network). The same ngspice
settings everywhere (reltol 1e-7, TMAX = tau/3000); the reference's own error is measured by
halving TMAX. The order: the least-squares slope of log(error) against log(h).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from granucond_fmu.errors import GranuCondError
from granucond_fmu.spice.cosim import cosimulate
from granucond_fmu.spice.transient import run_transient

from . import blocks

ROOT = Path(__file__).resolve().parents[1]
RHO_BED = 1.6e-5  # Ohm m: the particles' resistivity in the study's scene, bed ~19 mOhm
OPTIONS = "reltol=1e-7 abstol=1e-9 vntol=1e-9 chgtol=1e-16"

PULSE = dict(C=10e-3, V0=50.0, L=10e-6, ESR=5e-3, Cs=2.2e-3, t_on=0.1e-3, Ron=1e-4, t_end=3e-3)
BUCK = dict(Vin=12.0, f=20e3, duty=0.15, L=10e-6, RL=2e-3, C=2.2e-3, t_end=3e-3)


def pulse_tau(p=PULSE) -> float:
    """sqrt(L C) [s] of the pulse circuit."""
    return math.sqrt(p["L"] * p["C"])


def pulse_circuit(p=PULSE) -> str:
    """The capacitor-discharge circuit (module docstring) without the bed; the bank starts at
    V0 (`.tran ... uic`)."""
    return (f"resistance-sintering pulse: {p['C']!r} F bank at {p['V0']!r} V\n"
            f"c1 c 0 {p['C']!r} ic={p['V0']!r}\n"
            f"s1 c s ctl 0 swm\n.model swm sw(vt=0.5 vh=0 ron={p['Ron']!r} roff=1e4)\n"
            f"vctl ctl 0 pulse(0 1 {p['t_on']!r} 1n 1n 1 2)\n"
            f"l1 s l {p['L']!r}\nresr l p {p['ESR']!r}\ncs p 0 {p['Cs']!r}\n"
            "vsense p bt 0\n")


def buck_circuit(p=BUCK) -> str:
    """The buck converter (module docstring) without the bed."""
    T = 1.0 / p["f"]
    return (f"buck converter {p['Vin']!r} V, {p['f']!r} Hz, duty {p['duty']!r}\n"
            f"vin in 0 {p['Vin']!r}\n"
            f"vg g 0 pulse(0 1 0 10n 10n {p['duty'] * T - 10e-9!r} {T!r})\n"
            "s1 in sw g 0 swm\n.model swm sw(vt=0.5 vh=0 ron=1e-3 roff=1e5)\n"
            "d1 0 sw dm\n.model dm d(is=1e-6 n=1.2 rs=2e-3)\n"
            f"l1 sw l {p['L']!r}\nrl l p {p['RL']!r}\ncs p 0 {p['C']!r}\n"
            "vsense p bt 0\n")


# --------------------------------------------------------------------------------------------------
# the bed: GranuCond.fmu through fmpy
# --------------------------------------------------------------------------------------------------
def _testing():
    sys.path.insert(0, str(ROOT / "fmu_src"))
    try:
        import testing
    finally:
        sys.path.remove(str(ROOT / "fmu_src"))
    return testing


class FMUBed:
    """GranuCond.fmu as the co-simulation's bed (the protocol of granucond_fmu.spice.cosim):
    every electrode a voltage electrode; answer(V) sets `<pin>.voltage` and reads `<pin>.current`,
    `Y_<a>_<b>` and `joule_power`; step(t, h) is doStep."""

    def __init__(self, fmu_path, scene_file, *, name="bed"):
        self.slave = _testing().Slave(fmu_path, name)
        self.pins = [v.name[:-8] for v in self.slave.md.modelVariables
                     if v.name.endswith(".voltage") and v.causality == "input"]
        self.slave.init(scene_file=str(scene_file))
        s = self.slave
        self._vin = [s.vr(f"{p}.voltage") for p in self.pins]
        self._vout = ([s.vr(f"{p}.current") for p in self.pins]
                      + [s.vr(f"Y_{a}_{b}") for a in self.pins for b in self.pins]
                      + [s.vr("joule_power"), s.vr("electric_resistance")])
        self.resistance = []  # [Ohm] at every answer: the bed's R as the circuit met it

    def answer(self, V):
        k = len(self.pins)
        f = self.slave.fmu
        f.setReal(self._vin, [float(v) for v in V])
        out = np.array(f.getReal(self._vout))
        self.resistance.append(float(out[-1]))
        return out[:k], out[k:k + k * k].reshape(k, k), float(out[-2])

    def step(self, t, h):
        self.slave.step(h)
        if self.slave.errors():
            raise RuntimeError("GranuCond.fmu: " + " | ".join(self.slave.errors()))

    def __getitem__(self, name):
        return self.slave[name]

    def ledger(self, scene_file) -> dict:
        """The FMU's own energy ledger (Simulation.energy_balance [J]: electric, joule_heat,
        stored, baths, owed), read from its serialized FMU state (fmi2SerializeFMUstate: the
        Simulation's data-only state) restored into a Simulation of the scene."""
        from granucond_fmu.scene.toml import load_scene
        from granucond_fmu.simulation import Simulation

        f = self.slave.fmu
        state = f.getFMUState()
        try:
            blob = f.serializeFMUState(state)
        finally:
            f.freeFMUState(state)
        sim = Simulation(load_scene(scene_file))
        sim.set_state(blob, source="FMU state")
        return sim.energy_balance()

    def close(self):
        self.slave.close()


def _bed_text(heat: bool, rho: float) -> str:
    from granucond_fmu.gallery import small_copper_bed_toml

    # the text testing.static_scene_toml writes to its file
    text = small_copper_bed_toml(_testing().SEED, heat=heat, floor_temperature=None)
    old = "specificElectricalResistance = 1.7e-8\n"
    if old not in text:
        raise AssertionError("the small copper bed's resistivity line moved: " + old)
    return text.replace(old, f"specificElectricalResistance = {rho!r}\n", 1)


def static_bed_fmu(folder, *, heat=False, rho=RHO_BED):
    """(fmu path, scene path) of the small static bed (fmu_src/testing.static_scene_toml: 500
    spheres of 0.5 mm FCC between floor and lid) with particles of resistivity rho [Ohm m] (the
    study's 1.6e-5: a ~19 mOhm bed); heat=True: heat transfer from 293.15 K with no bath, so all
    Joule heat stays in the particles."""
    scene = Path(folder) / f"static_bed{'_heat' if heat else ''}.toml"
    scene.write_text(_bed_text(heat, rho))
    return _testing().build_once(folder, str(scene)), scene


def die_bed_text(*, rho=8e-7, lid_velocity=-5e-2, youngs_modulus=1e7) -> str:
    """The scene text of the compacting die: the small bed (fmu_src/testing.static_scene_toml:
    500 copper spheres of 0.5 mm, FCC, between floor and lid) with DEM (no gravity) inside the
    side walls of an open box (a generated `box` mesh, the die: no electrode, no heat bath) that
    touch the packing's outer spheres, Young's modulus softened to youngs_modulus [Pa] (contact
    areas of stiff copper: youngsModulusOriginal and use_heat_conduction_area), the lid driven
    down at lid_velocity [m/s], the network re-solved whenever a particle moved 0.1 um; heat
    transfer, no bath."""
    from granucond_fmu.scene.toml import parse_scene

    text = _bed_text(True, rho)
    sc = parse_scene(text)  # its file paths are absolute: no folder needed
    x, r = sc.particles.x, sc.particles.radius[:, None]
    lo, hi = [float(a) for a in (x - r).min(axis=0)], [float(a) for a in (x + r).max(axis=0)]
    box = (f'\n[[mesh]]\nid = "die"\ntype = "box"\nlo = [{lo[0]!r}, {lo[1]!r}, -0.001]\n'
           f'hi = [{hi[0]!r}, {hi[1]!r}, {hi[2] + 0.002!r}]\nopen_top = true\nn = 2\n'
           'material = "wall"\n')
    for old, new in (("youngsModulus = 1.1e11\n",
                      f"youngsModulus = {youngs_modulus!r}\nyoungsModulusOriginal = 1.1e11\n"),
                     ('voltage = 0.01\n', 'voltage = 0.01\n\n[mesh.motion]\nkind = "velocity"\n'
                      f'velocity = [0.0, 0.0, {lid_velocity!r}]\n' + box),
                     ('enable_electric_heating = "yes"\n', 'enable_electric_heating = "yes"\n'
                      'use_heat_conduction_area = "yes"\nskin_distance = 1e-7\n'),
                     ('[[material_interaction]]\n',
                      f'[[material]]\nname = "wall"\ndensity = 3900.0\n'
                      f'youngsModulus = {youngs_modulus!r}\npoissonsRatio = 0.22\n\n'
                      '[[material_interaction]]\nmaterials = ["copper", "wall"]\n'
                      'coefficientRestitution = 0.5\ncoefficientFriction = 0.1\n\n'
                      '[[material_interaction]]\n')):
        if old not in text:
            raise AssertionError("the small copper bed's scene text changed: " + old)
        text = text.replace(old, new, 1)
    return text + '\n[simulation]\nduration = 1.0\ntimestep = "auto"\ngravity = [0.0, 0.0, 0.0]\n'


def dynamic_bed_fmu(folder, **kw):
    """(fmu path, scene path) of the compacting die (die_bed_text, keywords to it): a bed whose
    resistance falls while the pulse runs, monotonically (the side walls keep it from
    spreading). Measured: R falls from ~22 to ~10 mOhm over 1.2 ms."""
    scene = Path(folder) / "die_bed.toml"
    scene.write_text(die_bed_text(**kw))
    return _testing().build_once(folder, str(scene)), scene


# --------------------------------------------------------------------------------------------------
# runs
# --------------------------------------------------------------------------------------------------
def monolithic(circuit: str, bed_text: str, t_end: float, tmax: float, grid) -> dict:
    """ngspice's own transient of circuit + bed_text (the bed's element lines), landing on
    `grid` [s]: t, V(bt) [V], I into the bed [A] and the energy delivered (trapezoidal) [J]."""
    text = (circuit + bed_text + f".options {OPTIONS}\n"
            f".tran {float(tmax)!r} {float(t_end)!r} 0 {float(tmax)!r} uic\n.end\n")
    r = run_transient(text, sources={}, vectors=["bt", "vsense#branch"],
                      breakpoints=[g for g in grid if 0 < g < t_end])
    V, I = r["bt"], r["vsense#branch"]
    P = V * I
    E = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(r.time))])
    return dict(t=r.time, V=V, I=I, E=E, seconds=r.seconds)


def cosim(circuit: str, bed, scheme: str, h: float, t_end: float, tmax: float):
    """One co-simulation (granucond_fmu.spice.cosim) with the study's ngspice settings."""
    return cosimulate(circuit, bed, {"floor": "0", "lid": "bt"}, h=h, t_end=t_end,
                      scheme=scheme, vectors=["vsense#branch"], max_step=tmax, options=OPTIONS,
                      uic=True)


def on_grid(t, x, grid):
    """x at the times of grid (every run lands on them: exact matches, within 1e-9 of a step)."""
    idx = np.searchsorted(t, grid - 1e-12 * max(grid[-1], 1e-30))
    idx = np.clip(idx, 0, len(t) - 1)
    # a run's points land on the grid to the rounding of its clock (eps t, ~1e-16 of a step
    # here); 1e-9 of a step still tells a landing from a neighbouring point a step away
    if np.max(np.abs(t[idx] - grid)) > 1e-9 * (grid[1] - grid[0]):
        raise AssertionError("a run did not land on the comparison grid")
    return x[idx]


def fitted_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def static_study(bed, circuit=None, *, tau=None, t_end=None, ms=(1, 3, 10, 30, 100),
                 tmax=None, log=print) -> dict:
    """The static-bed study of the module docstring on `bed` (an FMUBed of a static scene):
    h = tau / (10 m) for m in ms. Returns dict(rows [scheme, h, dI, dV, dE, seconds],
    ref (the monolithic waveforms), ref_error (dI, dV, dE of the reference against TMAX/2),
    runs {(scheme, m): CosimResult}, R_bed, orders {scheme: (order of dI, of dE)})."""
    circuit = circuit or pulse_circuit()
    tau = tau or pulse_tau()
    t_end = t_end or PULSE["t_end"]
    tmax = tmax or tau / 3000
    _, Y, _ = bed.answer(np.zeros(2))
    R = float(-1.0 / Y[0, 1])
    grid = np.arange(0.0, t_end * (1 + 1e-12), tau / 10)
    cmp = grid[1:]  # with uic ngspice reports no point at t = 0 (everything is 0 there)
    bed_text = f"rbed bt 0 {R!r}\n"  # the reduced subcircuit of a two-electrode bed
    ref = monolithic(circuit, bed_text, grid[-1], tmax, grid)
    half = monolithic(circuit, bed_text, grid[-1], tmax / 2, grid)

    def errors(t, I, V, E):
        Ir, Vr = on_grid(ref["t"], ref["I"], cmp), on_grid(ref["t"], ref["V"], cmp)
        dI = np.max(np.abs(on_grid(t, I, cmp) - Ir)) / np.max(np.abs(Ir))
        dV = np.max(np.abs(on_grid(t, V, cmp) - Vr)) / np.max(np.abs(Vr))
        dE = abs(E - ref["E"][-1]) / ref["E"][-1]
        return float(dI), float(dV), float(dE)

    ref_error = errors(half["t"], half["I"], half["V"], half["E"][-1])
    log(f"  monolithic reference: {len(ref['t'])} points, {ref['seconds']:.2f} s; against TMAX/2: "
        f"dI {ref_error[0]:.1e} dV {ref_error[1]:.1e} dE {ref_error[2]:.1e}")
    rows, runs = [], {}
    for scheme in ("explicit", "implicit"):
        for m in ms:
            h = tau / (10 * m)
            r = cosim(circuit, bed, scheme, h, grid[-1], min(tmax, h))
            c = r.circuit
            dI, dV, dE = errors(c.time, c["vsense#branch"], c["bt"], r.E_circuit[-1])
            # the monolithic run with the co-simulation's breakpoints (each restarts ngspice's
            # integration at first order): how much of the difference is ngspice's own
            same = monolithic(circuit, bed_text, grid[-1], min(tmax, h),
                              np.arange(1, round(grid[-1] / h) + 1) * h)
            dI_same = float(np.max(np.abs(on_grid(c.time, c["vsense#branch"], cmp)
                                          - on_grid(same["t"], same["I"], cmp)))
                            / np.max(np.abs(same["I"])))
            rows.append(dict(scheme=scheme, m=m, h=h, dI=dI, dV=dV, dE=dE, s=c.seconds,
                             late=r.late_requests, E_bed=r.E_bed[-1], E=r.E_circuit[-1],
                             dI_same=dI_same))
            runs[(scheme, m)] = r
            log(f"  {scheme:<8} h = tau/{10 * m:<5} dI {dI:.2e} dV {dV:.2e} dE {dE:.2e} "
                f"(dI against the same breakpoints {dI_same:.1e})  "
                f"{c.seconds:.2f} s, {len(c.time)} points, late requests {r.late_requests}")
    orders = {}
    for scheme in ("explicit", "implicit"):
        rr = [r for r in rows if r["scheme"] == scheme]
        orders[scheme] = (fitted_order([r["h"] for r in rr], [r["dI"] for r in rr]),
                          fitted_order([r["h"] for r in rr], [r["dE"] for r in rr]))
    return dict(rows=rows, ref=ref, ref_error=ref_error, runs=runs, R_bed=R, orders=orders,
                grid=grid, tau=tau)


@functools.lru_cache(maxsize=8)
def heat_capacity(scene_file) -> tuple[float, float | None]:
    """(sum of the particles' heat capacities m c [J/K], the DEM time step [s] or None) of a
    scene with heat transfer."""
    from granucond_fmu.scene.toml import load_scene
    from granucond_fmu.simulation import Simulation

    sim = Simulation(load_scene(scene_file))
    sim.initialize()
    heat = sim.dem.heat if sim.dem is not None else sim.heat
    return float(np.sum(heat.C)), (float(sim.dem.dt) if sim.dem is not None else None)


def energy_balance(fmu_path, scene_file, *, hs, scheme="implicit", circuit=None, t_end=None,
                   log=print) -> list:
    """The pulse into the bed with heat transfer and no bath: for each communication step h [s],
    E_circuit (integral of V I delivered at the terminals, from ngspice's accepted points),
    E_bed (sum of the FMU's joule_power x h), E_stored = sum(m c) x the rise of the FMU's
    temperature_mean (all particles alike), E_owed (the heat of the current partial DEM step,
    not yet in the particles: the FMU's ledger, read from its serialized state) and E_heat =
    E_stored + E_owed (no bath: the Joule heat GranuCond put into the particles) [J].
    d_bed = |E_bed - E_heat| / E_heat (the FMU against its own outputs), d_circuit =
    |E_circuit - E_heat| / E_heat (that and the coupling's error), d_ledger = |joule_heat -
    E_heat| / E_heat (the heat against the integral of the Joule sources on the FMU's clock,
    which also sees a re-solve inside a window); P_max [W], the largest joule_power the FMU
    reported."""
    circuit = circuit or pulse_circuit()
    t_end = t_end or PULSE["t_end"]
    C, dem_dt = heat_capacity(scene_file)
    rows = []
    for k, h in enumerate(hs):
        bed = FMUBed(fmu_path, scene_file, name=f"heat{k}")
        try:
            T0 = bed["temperature_mean"]
            r = cosim(circuit, bed, scheme, h, t_end, min(h, pulse_tau() / 3000))
            E_stored = C * (bed["temperature_mean"] - T0)
            led = bed.ledger(scene_file)
        finally:
            bed.close()
        E_heat = E_stored + led["baths"] + led["owed"]
        row = dict(h=h, E_circuit=float(r.E_circuit[-1]), E_bed=float(r.E_bed[-1]),
                   E_heat=float(E_heat), E_stored=float(E_stored), E_owed=float(led["owed"]),
                   ledger=led, dT=float(E_stored / C), scheme=scheme, run=r,
                   R=np.array(bed.resistance[1:]), dem_dt=dem_dt, P_max=float(np.max(r.P)))
        row["d_circuit"] = abs(row["E_circuit"] - row["E_heat"]) / row["E_heat"]
        row["d_bed"] = abs(row["E_bed"] - row["E_heat"]) / row["E_heat"]
        row["d_ledger"] = abs(led["joule_heat"] - row["E_heat"]) / row["E_heat"]
        rows.append(row)
        log(f"  {scheme} h = {h:.3g} s: circuit {row['E_circuit']:.6f} J, FMU sum P h "
            f"{row['E_bed']:.6f} J, heat C dT + owed {row['E_heat']:.6f} J (dT {row['dT']:.3f} "
            f"K, owed {row['E_owed']:.2e} J): circuit/heat {row['d_circuit']:.1e}, sum P h/heat "
            f"{row['d_bed']:.1e}, ledger/heat {row['d_ledger']:.1e}")
    return rows


# --------------------------------------------------------------------------------------------------
# the buck converter, plots, the report section
# --------------------------------------------------------------------------------------------------
def buck_study(bed, *, ms=(1, 10), log=print) -> dict:
    """The buck converter feeding the static bed: the monolithic run (TMAX = T/1000, T the
    switching period) and the co-simulations at h = T/(10 m), both couplings; errors as in
    static_study on the grid t = j T/10."""
    T = 1.0 / BUCK["f"]
    t_end = BUCK["t_end"]
    _, Y, _ = bed.answer(np.zeros(2))
    grid = np.arange(0.0, t_end * (1 + 1e-12), T / 10)
    bed_text = f"rbed bt 0 {float(-1 / Y[0, 1])!r}\n"
    ref = monolithic(buck_circuit(), bed_text, grid[-1], T / 1000, grid)
    Ir = on_grid(ref["t"], ref["I"], grid[1:])
    rows, runs = [], {}
    for scheme in ("explicit", "implicit"):
        for m in ms:
            h = T / (10 * m)
            r = cosim(buck_circuit(), bed, scheme, h, grid[-1], min(h, T / 1000))
            c = r.circuit
            dI = float(np.max(np.abs(on_grid(c.time, c["vsense#branch"], grid[1:]) - Ir))
                       / np.max(np.abs(Ir)))
            dE = float(abs(r.E_circuit[-1] - ref["E"][-1]) / ref["E"][-1])
            same = monolithic(buck_circuit(), bed_text, grid[-1], min(h, T / 1000),
                              np.arange(1, round(grid[-1] / h) + 1) * h)
            dI_same = float(np.max(np.abs(on_grid(c.time, c["vsense#branch"], grid[1:])
                                          - on_grid(same["t"], same["I"], grid[1:])))
                            / np.max(np.abs(Ir)))
            rows.append(dict(scheme=scheme, m=m, h=h, dI=dI, dE=dE, s=c.seconds,
                             dI_same=dI_same))
            runs[(scheme, m)] = r
            log(f"  buck {scheme:<8} h = T/{10 * m:<4} dI {dI:.2e} dE {dE:.2e} (against the same "
                f"breakpoints {dI_same:.1e}) {c.seconds:.2f} s")
    return dict(rows=rows, runs=runs, ref=ref, T=T)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_pulse(st, path):
    """Bed current, bed voltage and energy delivered: the monolithic run and the co-simulations
    at the coarsest step (tau/10), explicit and implicit."""
    plt = _plt()
    ref = st["ref"]
    m0 = min(m for _, m in st["runs"])
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(1e3 * ref["t"], ref["I"], "k-", lw=2.5, alpha=0.35, label="monolithic ngspice")
    ax[1].plot(1e3 * ref["t"], ref["V"], "k-", lw=2.5, alpha=0.35, label="monolithic ngspice")
    ax[2].plot(1e3 * ref["t"], ref["E"], "k-", lw=2.5, alpha=0.35, label="monolithic ngspice")
    for scheme, style in (("explicit", "C3--"), ("implicit", "C0:")):
        r = st["runs"][(scheme, m0)]
        c = r.circuit
        lab = f"co-simulation, {scheme}, h = tau/{10 * m0}"
        ax[0].plot(1e3 * c.time, c["vsense#branch"], style, lw=1.2, label=lab)
        ax[1].plot(1e3 * c.time, c["bt"], style, lw=1.2, label=lab)
        ax[2].plot(1e3 * r.t, r.E_circuit, style, lw=1.2, label=lab)
    ax[0].set_ylabel("bed current [A]")
    ax[1].set_ylabel("bed voltage [V]")
    ax[2].set_ylabel("energy delivered [J]")
    ax[2].set_xlabel("time [ms]")
    ax[0].set_title(f"10 mF / 50 V bank into the bed (R = {1e3 * st['R_bed']:.1f} mOhm), "
                    f"tau = {1e6 * st['tau']:.0f} us")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_order(st, dyn, path):
    """Error against the communication step: static bed (current, energy; both couplings, the
    reference's own error) and the dynamic bed's energy balance, with the fitted orders."""
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.3))
    tau = st["tau"]
    for scheme, c in (("explicit", "C3"), ("implicit", "C0")):
        rr = [r for r in st["rows"] if r["scheme"] == scheme]
        x = [tau / r["h"] for r in rr]
        o = st["orders"][scheme]
        ax[0].loglog(x, [r["dI"] for r in rr], "o-", color=c,
                     label=f"{scheme}: current (order {o[0]:.2f})")
        ax[0].loglog(x, [r["dE"] for r in rr], "s--", color=c,
                     label=f"{scheme}: energy (order {o[1]:.2f})")
    ax[0].axhline(max(st["ref_error"]), color="k", lw=0.8, ls=":",
                  label="monolithic reference: TMAX against TMAX/2")
    ax[0].set_xlabel("tau / h")
    ax[0].set_ylabel("max error / max |reference|")
    ax[0].set_title("static bed: co-simulation against the monolithic transient")
    tiny = 1e-17  # a difference of 0 on the log axis
    for scheme, c in (("explicit", "C3"), ("implicit", "C0")):
        rr = [r for r in dyn if r["scheme"] == scheme]
        if not rr:
            continue
        x = [tau / r["h"] for r in rr]
        o = fitted_order([r["h"] for r in rr], [r["d_circuit"] for r in rr])
        ax[1].loglog(x, [r["d_circuit"] for r in rr], "o-", color=c,
                     label=f"{scheme}: |E_circuit - E_heat| / E_heat (order {o:.2f})")
        ax[1].loglog(x, [max(r["d_bed"], tiny) for r in rr], "s--", color=c,
                     label=f"{scheme}: |sum P h - E_heat| / E_heat")
        ax[1].loglog(x, [max(r["d_ledger"], tiny) for r in rr], "^:", color=c,
                     label=f"{scheme}: |ledger - E_heat| / E_heat")
    if dyn and dyn[0].get("dem_dt"):
        ax[1].axvline(tau / dyn[0]["dem_dt"], color="k", lw=0.8, ls=":",
                      label="h = the DEM time step")
    ax[1].set_xlabel("tau / h")
    ax[1].set_ylabel("relative energy-balance error")
    ax[1].set_title("compacting die: energy against the heat in the particles")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_dynamic(dyn, path):
    """The compacting die at the finest step: its resistance, the current and the energies."""
    plt = _plt()
    r = min((q for q in dyn if q["scheme"] == "implicit"), key=lambda q: q["h"])
    run = r["run"]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(1e3 * run.t, 1e3 * r["R"][:len(run.t)], "C2",
               label="electric_resistance of the FMU at the communication points (steps: "
               "the network re-solves)")
    ax[0].legend(fontsize=7)
    ax[0].set_ylabel("bed resistance [mOhm]")
    ax[0].set_title(f"compacting die, implicit coupling, h = {1e6 * r['h']:.2f} us")
    ax[1].plot(1e3 * run.circuit.time, run.circuit["vsense#branch"], "C0", label="bed current")
    ax[1].set_ylabel("bed current [A]")
    ax[2].plot(1e3 * run.t, run.E_circuit, "C0", label="delivered by the circuit: int V I dt")
    ax[2].plot(1e3 * run.t, run.E_bed, "C3--", label="GranuCond: sum joule_power h")
    ax[2].plot([1e3 * run.t[-1]], [r["E_heat"]], "ko",
               label=f"GranuCond: sum(m c) dT_mean + owed = {r['E_heat']:.4f} J "
               f"(sum P h: {r['d_bed']:.0e} from it)")
    ax[2].set_ylabel("energy [J]")
    ax[2].set_xlabel("time [ms]")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[1].legend(fontsize=7)
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_buck(bk, path):
    """The buck converter's bed current and voltage, co-simulated (h = T/100) and monolithic,
    with a zoom on the last two switching periods."""
    plt = _plt()
    ref, T = bk["ref"], bk["T"]
    m = max(mm for _, mm in bk["runs"])
    fig, ax = plt.subplots(2, 2, figsize=(11, 6))
    for col, (lo, hi) in enumerate(((0.0, ref["t"][-1]), (ref["t"][-1] - 2 * T, ref["t"][-1]))):
        sel = (ref["t"] >= lo) & (ref["t"] <= hi)
        ax[0, col].plot(1e3 * ref["t"][sel], ref["I"][sel], "k-", lw=2.5, alpha=0.35,
                        label="monolithic ngspice")
        ax[1, col].plot(1e3 * ref["t"][sel], ref["V"][sel], "k-", lw=2.5, alpha=0.35,
                        label="monolithic ngspice")
        for scheme, style in (("explicit", "C3--"), ("implicit", "C0:")):
            c = bk["runs"][(scheme, m)].circuit
            s2 = (c.time >= lo) & (c.time <= hi)
            lab = f"co-simulation, {scheme}, h = T/{10 * m}"
            ax[0, col].plot(1e3 * c.time[s2], c["vsense#branch"][s2], style, lw=1.2, label=lab)
            ax[1, col].plot(1e3 * c.time[s2], c["bt"][s2], style, lw=1.2, label=lab)
        ax[1, col].set_xlabel("time [ms]")
    ax[0, 0].set_title(f"buck converter {BUCK['Vin']:g} V, {BUCK['f'] / 1e3:g} kHz, duty "
                       f"{BUCK['duty']:g} into the bed")
    ax[0, 1].set_title("the last two switching periods")
    ax[0, 0].set_ylabel("bed current [A]")
    ax[1, 0].set_ylabel("bed voltage [V]")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(outdir, log=print, *, full_subckt_tmax=None) -> str:
    """The whole co-simulation validation: static study, full-vs-reduced subcircuit check,
    dynamic energy balance, buck converter; writes the PNGs into outdir and returns the report's
    markdown section."""
    from granucond_fmu.scene.toml import load_scene
    from granucond_fmu.spice.netlist import build_subckt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    tau = pulse_tau()
    md = ["## ngspice co-simulation: GranuCond.fmu inside a circuit", "",
          "The bed is GranuCond.fmu, coupled to ngspice's shared library "
          "(granucond_fmu/spice/cosim.py: breakpoints at the communication times, the FMU "
          "stepped at each accepted one, EXTERNAL sources held over the window). Circuits and "
          "settings: validation/ngspice_cosim.py.", ""]
    with tempfile.TemporaryDirectory() as tmp:
        log("  static bed")
        fmu, scene = static_bed_fmu(tmp)
        bed = FMUBed(fmu, scene)
        try:
            st = static_study(bed, log=log)
            bk = buck_study(bed, log=log)
        finally:
            bed.close()
        # the reduced subcircuit (the reference) against the full one of 2530 resistors
        ftmax = full_subckt_tmax or tau / 100
        grid = st["grid"]
        sub = {red: build_subckt(load_scene(scene), "bed", reduced=red) for red in (False, True)}
        x = "xbed " + " ".join({"floor": "0", "lid": "bt"}[p] for p in sub[True].pins) + " bed\n"
        fr = {red: monolithic(pulse_circuit(), sub[red].text + x, grid[-1], ftmax, grid)
              for red in (False, True)}
        d_full = float(np.max(np.abs(on_grid(fr[False]["t"], fr[False]["I"], grid[1:])
                                     - on_grid(fr[True]["t"], fr[True]["I"], grid[1:])))
                       / np.max(np.abs(fr[False]["I"])))
        log(f"  full subcircuit against the reduced one (TMAX {ftmax:.2g} s): dI {d_full:.1e}, "
            f"{fr[False]['seconds']:.1f} s against {fr[True]['seconds']:.2f} s")
        log("  compacting bed")
        dfmu, dscene = dynamic_bed_fmu(tmp)
        dyn = []
        for scheme in ("implicit", "explicit"):
            dyn += energy_balance(dfmu, dscene, hs=[tau / m for m in (10, 20, 30, 100, 300)],
                                  scheme=scheme, t_end=1.2e-3, log=log)
    dem_dt = dyn[0]["dem_dt"]
    Rd = dyn[0]["R"][np.isfinite(dyn[0]["R"])]
    plot_pulse(st, outdir / "ngspice_cosim_pulse.png")
    plot_order(st, dyn, outdir / "ngspice_cosim_order.png")
    plot_dynamic(dyn, outdir / "ngspice_cosim_dynamic.png")
    plot_buck(bk, outdir / "ngspice_cosim_buck.png")
    e = st["ref_error"]
    md += [f"### Static bed (R = {1e3 * st['R_bed']:.2f} mOhm), capacitor-bank pulse, "
           f"tau = {1e6 * tau:.0f} us", "",
           f"Monolithic reference: the circuit with the bed's reduced subcircuit, TMAX = tau/3000; "
           f"its own error against TMAX/2: current {e[0]:.1e}, voltage {e[1]:.1e}, energy "
           f"{e[2]:.1e}. The full subcircuit (2530 resistors) against the reduced one (TMAX = "
           f"{ftmax:.2g} s): current {d_full:.1e} ({fr[False]['seconds']:.0f} s against "
           f"{fr[True]['seconds']:.2f} s).", "",
           "current error 2: against the monolithic run with the same breakpoints (every "
           "t_k: ngspice restarts its integration at each).", "",
           "| coupling | h | current error | voltage error | energy error | current error 2 | "
           "ngspice points | wall [s] |", "|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['scheme']} | tau/{10 * r['m']} | {r['dI']:.2e} | {r['dV']:.2e} | "
           f"{r['dE']:.2e} | {r['dI_same']:.1e} | "
           f"{len(st['runs'][(r['scheme'], r['m'])].circuit.time)} | {r['s']:.2f} |"
           for r in st["rows"]]
    oe, oi = st["orders"]["explicit"], st["orders"]["implicit"]
    md += ["", f"Fitted order (log error against log h): explicit current {oe[0]:.2f}, energy "
           f"{oe[1]:.2f} (expected 1: a zero-order hold of the bed's answer). Implicit: the "
           "static linear bed is exact in the Norton form; its difference to the reference "
           f"grows as h shrinks (fitted {oi[0]:.2f}) only because every communication time is "
           "a breakpoint that restarts ngspice's integration: against the monolithic run with "
           "the same breakpoints it is at rounding level (current error 2).", "",
           "![pulse](ngspice_cosim_pulse.png)", "", "![order](ngspice_cosim_order.png)", "",
           "### Compacting die: energy balance", "",
           "The small bed with DEM in a die (validation/ngspice_cosim.py dynamic_bed_fmu: side "
           "walls touching the packing, Young's modulus softened to 1e7 Pa with the stiff "
           "contact areas), its lid driven down at 5 cm/s: R falls monotonically from "
           f"{1e3 * Rd[0]:.1f} to {1e3 * Rd[-1]:.1f} mOhm during the pulse "
           f"(run to 1.2 ms; DEM time step {1e6 * dem_dt:.1f} us). E_circuit: integral of V I "
           "at the terminals from ngspice's accepted points; sum P h: the FMU's joule_power x h "
           "(the energy of its held outputs); E_heat = sum(m c) x the rise of temperature_mean "
           "+ the owed heat of the current partial DEM step (the FMU's ledger, read from its "
           "serialized state; heat transfer, no bath: all Joule heat stays in the particles); "
           "ledger: the FMU's joule_heat, the Joule sources integrated on its clock.", "",
           "| coupling | h | E_circuit [J] | sum P h [J] | E_heat [J] | owed [J] | "
           "abs(E_circuit - E_heat) / E_heat | abs(sum P h - E_heat) / E_heat | "
           "abs(ledger - E_heat) / E_heat |", "|---|---|---|---|---|---|---|---|---|"]
    md += [f"| {r['scheme']} | tau/{tau / r['h']:.0f} | {r['E_circuit']:.6f} | "
           f"{r['E_bed']:.6f} | {r['E_heat']:.6f} | {r['E_owed']:.1e} | {r['d_circuit']:.1e} | "
           f"{r['d_bed']:.1e} | {r['d_ledger']:.1e} |" for r in dyn]
    for scheme in ("implicit", "explicit"):
        rr = [r for r in dyn if r["scheme"] == scheme]
        md.append(f"\n{scheme}: fitted order of abs(E_circuit - E_heat) / E_heat "
                  f"{fitted_order([r['h'] for r in rr], [r['d_circuit'] for r in rr]):.2f}")
    md += ["", "The heat in the particles is the integral of the Joule sources on the FMU's "
           "clock to rounding at every h (last column): the sources in effect since the last "
           "DEM step are owed and paid into the next one (Simulation.energy_balance). Against "
           "the FMU's own outputs (sum P h) it differs by the grid re-solves of the 50-step "
           "checks (steps 50 and 100 here) that fall inside a window: they heat from their "
           "grid time, so that the heat does not depend on how the host cuts time, where the "
           "host, holding the window's outputs, cannot see them; the difference shrinks with "
           "h. E_circuit against E_heat is the coupling's error, falling with h."]
    md += ["", "![dynamic](ngspice_cosim_dynamic.png)", "",
           "### Buck converter feeding the static bed", "",
           f"Reference: the monolithic run, TMAX = T/1000 (T = {1e6 * bk['T']:.0f} us, the "
           "switching period); current error 2: against the monolithic run with the same "
           "breakpoints.", "",
           "| coupling | h | current error | energy error | current error 2 | wall [s] |",
           "|---|---|---|---|---|---|"]
    md += [f"| {r['scheme']} | T/{10 * r['m']} | {r['dI']:.2e} | {r['dE']:.2e} | "
           f"{r['dI_same']:.1e} | {r['s']:.2f} |" for r in bk["rows"]]
    md += ["", "![buck](ngspice_cosim_buck.png)", ""]
    return "\n".join(md) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.ngspice_cosim",
                                description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default="ngspice_cosim_report", help="output directory")
    blocks.add_markdown_option(p)
    a = p.parse_args(argv)
    names = {"cosim-static": "Static bed", "cosim-die": "Compacting die",
             "cosim-buck": "Buck converter"}
    try:
        run_info = blocks.start("ngspice_cosim", argv, a.markdown, names)
    except GranuCondError as e:
        return blocks.refuse(e)
    md = run(a.output)
    Path(a.output, "ngspice_cosim.md").write_text(md)
    print(md)
    blocks.write(a.markdown, run_info, {n: blocks.section(md, h) for n, h in names.items()})
    print(f"written {a.output}/ngspice_cosim.md and its PNG plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
